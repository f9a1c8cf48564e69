"""``DivePlane-v0`` as a native vector environment: one batched RK4 step for all rows.

Row ``i`` is the single :class:`~auv_envs.envs.dive_plane.DivePlaneEnv` with the same settings
and seed. The per-episode draws of true plant, speed and depth command are the single env's own
formulas (:func:`~auv_envs.envs.dive_plane.episode_draws`, ``episode_from_uniforms``), read from
per-row generators (:class:`~auv_envs.vector.common.UniformStreams`) for all resetting rows at
once. The plant step is the single env's RK4 for arrays (the vector field in the model's matrix form,
see :meth:`DivePlaneVectorEnv._rk4`); the reward, termination, observation and ``info`` rules below are
the single env's, written for arrays (``tests/test_vector_env.py`` checks them against N
single envs).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from auv_envs.envs import dive_plane as single
from auv_envs.envs.dive_plane import DivePlaneEnv, episode_draws, episode_from_uniforms
from auv_envs.models.remus import FEATURES, N_COEFFICIENTS, dynamics_coefficients
from auv_envs.trig import cos_sin_from_half_angle
from auv_envs.vector.common import NativeVectorEnv, UniformStreams

__all__ = ["DivePlaneVectorEnv"]

DEG = math.pi / 180.0


class DivePlaneVectorEnv(NativeVectorEnv):
    """``num_envs`` independent ``DivePlane-v0`` environments stepped as one batch.

    Created by ``gym.make_vec("DivePlane-v0", num_envs=N, **kwargs)`` or directly. Every
    keyword of ``DivePlane-v0`` is accepted and means the same (shared by all rows: per-row
    randomness comes from ``plant_uncertainty``, ``speed=(lo, hi)`` and ``depth="random"``
    with per-row seeds), plus ``autoreset_mode``, ``max_episode_steps`` and ``return_info`` as in
    :class:`~auv_envs.vector.bauv_yaw.BAUVYawVectorEnv`, whose docstring describes the seeding
    convention (``seed=s`` gives row ``i`` the seed ``s + i``), the three autoreset modes
    (default ``NextStep``, declared in ``metadata["autoreset_mode"]``), the in-env time limit,
    the action checks (shape ``(num_envs, 1)``, ``ValueError`` on a wrong shape or NaN, state
    untouched) and the ``info`` layout (the single env's keys as arrays with ``_key`` masks).

    Attributes: ``single_env`` (build policies from it), ``nominal_model``, ``T``, ``dt``,
    ``n_steps``, ``max_fin_angle``, ``control_limit``, ``observation_fields``,
    ``signal_names``.
    """

    ENV_ID = "DivePlane-v0"

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        return_info: bool = True,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        n = self._configure(num_envs, autoreset_mode, max_episode_steps, return_info, render_mode)

        base = self.single_env = DivePlaneEnv(**env_kwargs)  # validates the settings
        self.render_mode = None
        self.scenario = base.scenario
        self.nominal_model = base.nominal_model
        self.T = self.dt = base.T
        self.substeps = base.substeps
        self.n_steps = base.n_steps
        self.duration = base.duration
        self.max_fin_angle = base.max_fin_angle
        self.control_limit = base.control_limit
        self.observation_fields = base.observation_fields
        self.signal_names = dict(base.signal_names)
        self._depth_error_scale, self._fin_weight = base.depth_error_scale, base.fin_weight
        self._max_pitch, self._max_depth_error = base.max_pitch, base.max_depth_error
        self.single_observation_space = base.observation_space
        self.single_action_space = base.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._high = base.observation_space.high

        # Per-row plants: one shared coefficient vector unless plants or speeds differ per row.
        lo, hi = base.speed_range
        self._per_row_plants = base.plant_uncertainty > 0.0 or hi > lo
        self._draws = episode_draws(base.plant_uncertainty, base.speed_range, base.command)
        self._streams = UniformStreams(n)
        fixed = base.true_model.params  # the fixed true plant (at the nominal speed) before any reset
        c = dynamics_coefficients(fixed, fixed.U)
        if c.shape != (N_COEFFICIENTS,) or len(FEATURES) != 9:
            raise RuntimeError(f"unexpected coefficient layout {c.shape}")
        self._C = np.asfortranarray(np.repeat(c[None], n, axis=0))  # (n, 19), columns contiguous
        self._U = np.full(n, fixed.U)
        self._fixed_true_params = fixed
        self._x0 = np.array(base.initial_state)
        self._state = np.repeat(self._x0[:, None], n, axis=1)  # rows w, q, z, theta
        self._cos_th = np.cos(self._state[3])
        self._sin_th = np.sin(self._state[3])
        self._X = np.zeros(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._done: np.ndarray | None = None  # rows that ended and wait for their reset
        # The depth command: one sequence shared by the rows (validated by the single env), or a
        # constant per row (a number, or drawn at each reset for depth="random").
        self._sequence = None if _is_constant(base.episode_command) else base.reference_sequence
        self._depth = np.full(n, base.reference_sequence[0])
        self._r_k = self._reference()  # z_r(kT) of every row now (a new array at every step and reset)

    # ------------------------------------------------------------------ per-row episodes
    def _begin_episodes(self, rows: np.ndarray) -> None:
        """Draw and start a new episode in each of ``rows`` (the single env's reset, per row)."""
        if self._draws:
            base = self.single_env
            params, U, depth = episode_from_uniforms(self._streams.draw(rows, self._draws), base)
            if self._per_row_plants:
                self._U[rows] = U
                for j, i in enumerate(rows.tolist()):
                    true_params = self._fixed_true_params if params is None else params[j]
                    self._C[i] = dynamics_coefficients(true_params, float(U[j]))
            if depth is not None:
                self._depth = self._depth.copy()  # arrays handed out in info stay unchanged
                self._depth[rows] = depth
        self._state[:, rows] = self._x0[:, None]
        self._cos_th[rows] = math.cos(self._x0[3])
        self._sin_th[rows] = math.sin(self._x0[3])
        self._X = self._X.copy()
        self._X[rows] = 0.0
        self._k[rows] = 0
        self._r_k = self._reference()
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

        # The single env's step, for arrays of rows (DivePlaneEnv.step).
        saturated = (a >= single._SATURATION_THRESHOLD) | (a <= -single._SATURATION_THRESHOLD)
        a = np.minimum(np.maximum(a, -1.0), 1.0)
        delta = a * self.max_fin_angle
        x = self._state
        w0 = x[0]
        new = self._rk4(x, delta)
        w, q, z, th = new
        U = self._U
        cos_th, sin_th = np.empty_like(th), np.empty_like(th)
        cos_sin_from_half_angle(0.5 * th, cos_th, sin_th)
        # Earth-fixed horizontal speed U cos(theta) + w sin(theta), trapezoidal rule (diagnostic).
        self._X = self._X + 0.5 * self.T * (U * self._cos_th + w0 * self._sin_th + U * cos_th + w * sin_th)
        self._cos_th, self._sin_th = cos_th, sin_th
        self._state = new
        self._k = k1 = self._k + 1
        self._r_k = r_k = self._reference()
        err = z - r_k
        e = err / self._depth_error_scale
        reward = -(e * e + self._fin_weight * a * a)
        finite = np.isfinite(w) & np.isfinite(q) & np.isfinite(z) & np.isfinite(th)
        terminated = ~finite | (np.abs(th) > self._max_pitch) | (np.abs(err) > self._max_depth_error)
        if terminated.any():  # charge the remaining steps at the bound's cost: ending early never pays
            bound = (self._max_depth_error / self._depth_error_scale) ** 2 + self._fin_weight
            reward = np.where(terminated, np.where(finite, reward, -bound) - bound * (self.n_steps - k1), reward)
        truncated = ~terminated & (k1 >= self.n_steps)
        if self.max_episode_steps is not None:
            truncated |= k1 >= self.max_episode_steps
        if resetting is not None:  # NextStep: these rows only reset in this step
            self._restart(resetting, reward, terminated, truncated, delta, saturated)
        obs = self._observation()
        info = self._info(delta, saturated, None)
        done = terminated | truncated
        if done.any():
            obs, info = self._end_step(done, obs, info, delta, saturated)
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ helpers
    def _rk4(self, x: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The single env's RK4 (``remus.step_interval``: ``substeps`` steps, delta held) for all rows.

        The vector field is evaluated in the model's documented form ``(wdot, qdot) = C phi``
        (``remus.FEATURES``, ``dynamics_coefficients``): one (2, 9) x (9, n) product per stage
        instead of ~30 array operations; ``zdot = w cos(theta) - U sin(theta)``, ``thetadot = q``.
        Equal to the model's own RK4 to round-off (tests/test_vector_env.py).
        """
        n = self.num_envs
        h = self.T / self.substeps
        half, sixth = 0.5 * h, h / 6.0
        phi = np.empty((9, n))
        phi[8] = delta
        C = self._C
        U = C[:, 18] if self._per_row_plants else C[0, 18]
        if self._per_row_plants:
            M = np.ascontiguousarray(C[:, :18].T.reshape(2, 9, n))  # (2, 9, n): per-row C
        else:
            M = C[0, :18].reshape(2, 9)

        def rates(s: np.ndarray) -> np.ndarray:
            w, q, th = s[0], s[1], s[3]
            phi[0:2] = s[0:2]  # w, q
            np.abs(s[0:2], out=phi[2:4])
            phi[2:4] *= s[0:2]  # w|w|, q|q|
            np.multiply(q, q, out=phi[4])
            np.multiply(w, q, out=phi[5])
            cos_sin_from_half_angle(0.5 * th, phi[6], phi[7])
            k = np.empty((4, n))
            if self._per_row_plants:
                k[:2] = np.einsum("rkn,kn->rn", M, phi)
            else:
                np.matmul(M, phi, out=k[:2])
            np.multiply(w, phi[6], out=k[2])
            k[2] -= U * phi[7]
            k[3] = q
            return k

        for _ in range(self.substeps):
            k1 = rates(x)
            k2 = rates(x + half * k1)
            k3 = rates(x + half * k2)
            k4 = rates(x + h * k3)
            x = x + sixth * (k1 + 2.0 * (k2 + k3) + k4)
        return x

    def _observation(self) -> np.ndarray:
        x = self._state
        obs = np.empty((self.num_envs, 6), dtype=np.float32)
        obs[:, :4] = x.T
        obs[:, 4] = self._r_k
        obs[:, 5] = self._U
        w, q, z, th = x
        inside = (np.abs(w) < 20.0) & (np.abs(q) < 20.0) & (np.abs(z) < 1e4) & (np.abs(th) < np.pi)  # NaN: False
        if not inside.all():
            rows = ~inside
            obs[rows] = np.clip(np.nan_to_num(obs[rows], nan=0.0), -self._high, self._high)
        return obs

    def _info(self, delta: np.ndarray, saturated: np.ndarray, mask: np.ndarray | None) -> dict[str, Any]:
        if not self.return_info:
            return {}
        w, q, z, th = self._state
        r_k = self._r_k
        info = {
            "time": self._k * self.T,
            "z": z.copy(),
            "reference": r_k,
            "error": z - r_k,
            "fin_angle": delta,
            "fin_angle_deg": delta / DEG,
            "fin_saturated": saturated,
            "w": w.copy(),
            "q": q.copy(),
            "theta": th.copy(),
            "U": self._U.copy(),
            "X": self._X,
        }
        return self._with_masks(info, mask)

    def close_extras(self, **kwargs: Any) -> None:
        self.single_env.close()


def _is_constant(command: Any) -> bool:
    return isinstance(command, int | float)
