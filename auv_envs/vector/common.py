"""Pieces shared by the native vector environments."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from auv_envs.envs.validation import real_action_array

__all__ = ["DrawnAhead", "NativeVectorEnv", "UniformStreams", "parse_autoreset_mode", "reset_request"]

#: Uniform draws buffered per row (a BAUV reset takes at most 16, a DivePlane reset 16).
STREAM_BUFFER = 256


def reset_request(
    num_envs: int, seed: int | Sequence[int | None] | None, options: dict[str, Any] | None, env_id: str
) -> tuple[list[int | None], np.ndarray]:
    """Per-row seeds and the reset mask of ``VectorEnv.reset(seed=..., options=...)``.

    Seeds follow Gymnasium's convention: an int ``s`` gives row ``i`` the seed ``s + i``, a
    sequence gives one seed (or ``None``: keep the row's generator) per row. The only option is
    ``reset_mask``, a bool array of ``num_envs`` with at least one ``True``.
    """
    n = num_envs
    if seed is None:
        seeds: list[int | None] = [None] * n
    elif _is_seed(seed):
        seeds = [int(seed) + i for i in range(n)]
    elif isinstance(seed, Sequence | np.ndarray) and not isinstance(seed, str | bytes):
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed: a sequence must have num_envs = {n} entries, got {len(seeds)}")
        bad = [i for i, s in enumerate(seeds) if s is not None and not _is_seed(s)]
        if bad:  # checked before any row is reseeded
            raise ValueError(
                f"seed: entries must be non-negative integers or None; entries {bad[:10]} are "
                f"{[seeds[i] for i in bad[:10]]}"
            )
        seeds = [None if s is None else int(s) for s in seeds]
    else:
        raise ValueError(
            f"seed must be None, a non-negative integer or a sequence of {n} of them (or None), got {seed!r}"
        )
    options = dict(options or {})
    mask = options.pop("reset_mask", None)
    if options:
        raise ValueError(f"{env_id} vector reset takes only the option 'reset_mask', got {sorted(options)}")
    if mask is None:
        mask = np.ones(n, dtype=bool)
    elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,) and mask.any()):
        raise ValueError(f"options['reset_mask'] must be a bool numpy array of shape ({n},) with a True entry")
    return seeds, mask


def _is_seed(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_) and value >= 0


def parse_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """An :class:`AutoresetMode` from itself, its value (``"NextStep"``) or name (``"next_step"``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    for m in AutoresetMode:
        if mode in (m.value, m.name, m.name.lower()):
            return m
    valid = [m.value for m in AutoresetMode]
    raise ValueError(f"autoreset_mode must be an AutoresetMode or one of {valid}, got {mode!r}")


class NativeVectorEnv(gym.vector.VectorEnv):
    """Shared settings, action checks and autoreset rule of the native vector environments.

    A subclass steps all rows with one set of NumPy operations and provides ``ENV_ID``,
    ``_streams`` (:class:`UniformStreams`), ``_k`` (step counter per row), ``_done`` (see
    :meth:`_rows_to_restart`) and three hooks: ``_begin_episodes(rows)`` (draw and start new
    episodes), ``_observation()`` and ``_info(control, saturated, mask)`` of the current state.
    """

    #: The registered id of the single env (named in error messages).
    ENV_ID = ""

    def _adopt_task(self, task: Any) -> None:
        """Take the task's policy view and spaces: ``single_env`` is the task itself (what a policy
        reads: nominal model, T, limits, observation fields, spaces), and the attributes every
        native vector env offers are the task's (the spaces batched over ``num_envs`` rows)."""
        self.task = self.single_env = task
        self.render_mode = None
        self.nominal_model, self.T, self.n_steps, self.duration = (
            task.nominal_model,
            task.T,
            task.n_steps,
            task.duration,
        )
        self.control_limit, self.observation_fields = task.control_limit, task.observation_fields
        self.signal_names, self.signal_units = dict(task.signal_names), dict(task.signal_units)
        self.figure_layout = task.figure_layout
        self.single_observation_space, self.single_action_space = task.observation_space, task.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _configure(
        self,
        num_envs: int,
        autoreset_mode: AutoresetMode | str,
        max_episode_steps: int | None,
        return_info: bool,
        render_mode: str | None,
    ) -> int:
        """Validate and store the settings every native vector env has; returns ``num_envs``."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        n = self.num_envs = int(num_envs)
        if render_mode is not None:
            raise ValueError(
                f"{type(self).__name__} does not render; use render_mode=None, or "
                "gym.make_vec(..., vectorization_mode='sync', render_mode=...) for frames"
            )
        self.autoreset_mode = parse_autoreset_mode(autoreset_mode)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or int(max_episode_steps) != max_episode_steps or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        if not isinstance(return_info, bool | np.bool_):
            raise TypeError(f"return_info must be a bool, got {return_info!r}")
        self.return_info = bool(return_info)
        self._all_rows = np.ones(n, dtype=bool)
        self._all_rows.flags.writeable = False  # the shared "_key" mask of every info entry
        self._all_masks: dict[tuple[str, ...], dict[str, np.ndarray]] = {}  # info keys -> {"_key": all rows}
        return n

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all rows, or the rows of ``options["reset_mask"]`` (bool array of ``num_envs``).

        Seeds as :func:`reset_request`; the seeded rows' streams are reseeded, then the reset
        rows start new episodes. The info's masks mark the reset rows.
        """
        n = self.num_envs
        seeds, mask = reset_request(n, seed, options, self.ENV_ID)
        rows = np.flatnonzero(mask)
        for i in rows.tolist():
            if seeds[i] is not None:
                self._streams.seed(i, seeds[i])
        self._begin_episodes(rows)
        info = self._info(np.zeros(n), np.zeros(n, dtype=bool), mask.copy())
        return self._observation(), info

    def _with_masks(self, info: dict[str, Any], mask: np.ndarray | None) -> dict[str, Any]:
        """``info`` with Gymnasium's vector-info mask ``_key`` for every key (all rows if None)."""
        names = tuple(info)
        masks = self._all_masks.get(names)
        if masks is None:  # the key list is the same at every step: built once
            masks = self._all_masks[names] = dict.fromkeys([f"_{key}" for key in names], self._all_rows)
        info.update(masks if mask is None else dict.fromkeys(masks, mask))
        return info

    def _restart(self, rows: np.ndarray, *step_arrays: np.ndarray) -> None:
        """NextStep: start the episodes of ``rows`` (ended at the previous step) in this step;
        their step output is the reset's: zeros (reward, flags, control, saturation) in
        ``step_arrays``."""
        self._begin_episodes(rows)
        for array in step_arrays:
            array[rows] = 0

    def _end_step(
        self, done: np.ndarray, obs: np.ndarray, info: dict[str, Any], control: np.ndarray, saturated: np.ndarray
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The autoreset rule for the rows that ended in this step (``done`` has a True entry).

        SameStep: they are reset now, the returned observation and info are the new episodes',
        the last ones go to ``info["final_obs"]``/``info["final_info"]``. NextStep/Disabled:
        they are remembered for the next step (or the next reset).
        """
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            self._done = done  # read by _rows_to_restart
            return obs, info
        rows = np.flatnonzero(done)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in rows.tolist():
            final_obs[i] = obs[i].copy()
        final_info = {key: (done if key.startswith("_") else value) for key, value in info.items()}
        self._begin_episodes(rows)
        control, saturated = control.copy(), saturated.copy()  # final_info holds the old arrays
        control[rows] = 0.0
        saturated[rows] = False
        obs, info = self._observation(), self._info(control, saturated, None)
        info["final_obs"], info["_final_obs"] = final_obs, done
        info["final_info"], info["_final_info"] = final_info, done
        return obs, info

    def _actions(self, actions: Any) -> np.ndarray:
        n = self.num_envs
        if type(actions) is np.ndarray and actions.shape == (n, 1) and actions.dtype.kind == "f":
            a = actions[:, 0].astype(np.float64)
        else:
            arr = real_action_array(actions, f"({n}, 1) in [-1, 1]")
            if arr.shape not in ((n, 1), (n,)):
                raise ValueError(f"actions must have shape ({n}, 1) (or ({n},)), values in [-1, 1]; got {arr.shape}")
            a = arr.reshape(n).copy()
        # A finite sum means every entry is finite (inf or NaN anywhere makes it inf or NaN); the
        # elementwise test, 2x dearer, only runs when it is not (or when the sum overflowed).
        if not math.isfinite(a.sum()) and not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"actions must be finite (shape ({n}, 1), values in [-1, 1]); rows {bad[:10]} are not")
        return a

    def _clear_done(self, rows: np.ndarray) -> None:
        """Rows ``rows`` start new episodes: they are no longer waiting for a reset."""
        if self._done is not None:
            self._done[rows] = False
            if not self._done.any():
                self._done = None

    def _rows_to_restart(self) -> np.ndarray | None:
        """Rows that ended at the previous step and restart in this one (NextStep autoreset:
        their step is computed, then ignored, and they are reset); ``None`` if there are none.
        Needs ``self._done`` (bool per row, or None: no row waits) and ``self._k`` (step counter
        per row)."""
        if self._done is None:
            return None
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise RuntimeError(
                f"rows {np.flatnonzero(self._done).tolist()} ended; with autoreset_mode=Disabled call "
                "reset(options={'reset_mask': mask}) first"
            )
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            rows = self._done.nonzero()[0]  # flatnonzero's result for a 1-d array, at a third of its cost
            self._k[rows] = 0
            self._done = None  # all of them restart now
            return rows
        return None


class UniformStreams:
    """Per-row ``numpy`` Generators read through buffers of their ``random()`` draws.

    ``draw(rows, count)`` returns the next ``count`` uniforms of every row in ``rows`` as one
    ``(len(rows), count)`` array, refilling a row's buffer from its generator only when it runs
    low. The numbers are each generator's own stream in order (``random(a)`` then ``random(b)``
    gives the values of ``random(a + b)``), so a row reproduces a single env that draws from an
    identically seeded generator. A row's generator is created (unseeded) on its first draw.
    """

    def __init__(self, n: int, length: int = STREAM_BUFFER) -> None:
        self.generators: list[np.random.Generator | None] = [None] * n
        #: Per row, how many times it was seeded: draws read ahead of a reseed are void.
        self.version = np.zeros(n, dtype=np.int64)
        self.seeds = 0  #: reseeds of any row (the sum of version)
        self.length = length
        self._buffer = np.empty((n, length))
        self._position = np.full(n, length, dtype=np.intp)  # empty: filled on the first draw
        self._offsets = np.arange(length)

    def seed(self, i: int, seed: int) -> None:
        """Give row ``i`` a new generator seeded with ``seed`` (as ``Env.reset(seed=...)``)."""
        self.generators[i] = seeding.np_random(seed)[0]
        self._position[i] = self.length
        self.version[i] += 1
        self.seeds += 1

    def draw(self, rows: np.ndarray, count: int) -> np.ndarray:
        if not 0 <= count <= self.length:
            raise ValueError(f"count must be in [0, {self.length}], got {count}")
        position = self._position[rows]
        for j in np.flatnonzero(position + count > self.length).tolist():
            i, used = int(rows[j]), int(position[j])
            generator = self.generators[i]
            if generator is None:
                generator = self.generators[i] = seeding.np_random()[0]
            left = self.length - used
            self._buffer[i, :left] = self._buffer[i, used:]
            self._buffer[i, left:] = generator.random(used)
            position[j] = 0
        # One flat take (half the time of the 2-d fancy index on the same entries).
        u = self._buffer.take((rows * self.length + position)[:, None] + self._offsets[:count])
        self._position[rows] = position + count
        return u


class DrawnAhead:
    """Which rows have their next episode drawn ahead from their stream (:class:`UniformStreams`).

    What a row drew before its stream was reseeded (``reset(seed=...)``) is void: the row is stale
    again, as is a row whose drawn episode was used by a reset."""

    def __init__(self, streams: UniformStreams, ready: np.ndarray) -> None:
        self._streams = streams
        self._ready = np.array(ready, dtype=bool)
        self._version = streams.version.copy()
        self._seeds = streams.seeds  # the streams' reseeds already taken into _ready

    def _void_reseeded(self) -> None:
        if self._seeds != self._streams.seeds:  # only after a reseed: one int compare per call otherwise
            self._ready &= self._version == self._streams.version
            self._seeds = self._streams.seeds

    def stale(self) -> np.ndarray:
        """Per row (bool): no valid next episode drawn."""
        self._void_reseeded()
        return ~self._ready

    def ready(self, rows: np.ndarray) -> bool:
        """Whether every one of ``rows`` has a valid next episode drawn."""
        self._void_reseeded()
        return np.count_nonzero(self._ready[rows]) == len(rows)

    def drawn(self, rows: np.ndarray) -> None:
        """``rows`` have their next episode drawn from their streams as they are now."""
        self._ready[rows] = True
        self._version[rows] = self._streams.version[rows]

    def used(self, rows: np.ndarray) -> None:
        """``rows`` started their drawn episode: the next one is still to draw."""
        self._ready[rows] = False
