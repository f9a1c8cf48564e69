"""``BAUVYaw-v0``: heading control of the biorobotic AUV with two oscillating pectoral fins."""

from __future__ import annotations

import inspect
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from auv_envs.envs.validation import require, scalar_action
from auv_envs.models.bauv import (
    FIN_VECTORS,
    PLANT_FACTOR_NAMES,
    BAUVParameters,
    BAUVYawModel,
    IntersampleResponse,
    WaveDisturbance,
    perturb_parameters,
    perturbed_parameter_arrays,
    plant_factors_from_uniforms,
)
from auv_envs.references import RandomCommand, make_command, reference_output
from auv_envs.rendering import Panel, render_panels
from auv_envs.scenarios import Scenario, get_scenario

__all__ = [
    "BAUVYawEnv",
    "batched_step_outcome",
    "draw_episode",
    "early_end_reward",
    "envelope_bounds",
    "episode_draws",
    "fin_mean_coefficients",
    "info_load_coefficients",
    "step_info",
    "step_outcome",
    "true_plant_from_uniforms",
]

DEG = math.pi / 180.0
OBSERVATION_MODES = ("state", "output")
# Validity envelope of the linearized model (U = 0.7 m/s): leaving it terminates the episode.
MAX_SWAY_SPEED = 5.0  # m/s
MAX_YAW_RATE = 5.0  # rad/s
SATURATION_THRESHOLD = 1.0 - 1e-6  # |action| at or above this: the bias is at max_bias
OBSERVATION_FIELDS = {
    "state": ("v", "r", "psi", "psi_cmd", "psi_ref"),
    "output": ("psi", "psi_cmd", "psi_ref"),
}

# Settings a scenario or the caller may give; None means "not given" (scenario, then default).
_DEFAULTS: dict[str, Any] = {
    "command": "random",
    "duration": 60.0,
    "fin_offset": None,  # None: keep the parameters' value (0.01 m)
}


class BAUVYawEnv(gym.Env):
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
    bounds: 5 m/s for v, 5 rad/s for r, the command's largest ``|r(kT)|`` for ``psi_cmd`` and
    ``psi_ref``, and that plus ``max_heading_error + pi`` for psi (unwrapped).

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
    * ``truncated``: the scenario's duration is reached (``round(duration / T)`` steps).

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
    | wave                 | None            | ``WaveDisturbance`` or dict of its fields (Remark 2)      |
    | error_scale          | 10 deg (rad)    | reward error scale [rad]                                  |
    | bias_weight          | 0.1             | reward weight of ``action^2``                             |
    | max_heading_error    | 90 deg (rad)    | termination bound on ``|e|`` [rad]                        |
    | parameters           | section 4.3     | nominal ``BAUVParameters``                                |
    | render_mode          | None            | ``"rgb_array"``: heading vs reference and X-Y track       |

    ``env.unwrapped.nominal_model`` is the nominal :class:`BAUVYawModel` (no perturbation, no
    wave): what a model-based controller may use. The true plant is never exposed to policies.
    ``info`` holds ``time`` [s], ``psi``, ``reference`` (y_m), ``command`` (r), ``error`` [rad],
    ``bias`` [rad], ``bias_deg`` [deg], ``bias_saturated``, ``force`` [N] and ``moment`` [N m]
    (cycle means of the net fin force and moment), ``v`` [m/s], ``yaw_rate`` [rad/s], ``X``,
    ``Y`` [m]. :meth:`last_interval` gives the exact intersample response of the last step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}
    #: Which ``info`` keys hold the controlled output, its reference, the error, the physical
    #: control [rad] and its saturation flag: read by the generic rollout and metrics code.
    signal_names = {
        "output": "psi",
        "reference": "reference",
        "error": "error",
        "control": "bias",
        "saturated": "bias_saturated",
    }

    def __init__(
        self,
        *,
        scenario: str | None = None,
        observation: str = "state",
        command: Any = None,
        duration: float | None = None,
        fin_offset: float | None = None,
        n_fins: int = 1,
        fin_frequency: float | None = None,
        cycles_per_decision: int = 1,
        max_bias: float = 60.0 * DEG,
        plant_uncertainty: float = 0.0,
        plant_factors: dict[str, float] | None = None,
        wave: WaveDisturbance | dict[str, float] | None = None,
        error_scale: float = 10.0 * DEG,
        bias_weight: float = 0.1,
        max_heading_error: float = 90.0 * DEG,
        parameters: BAUVParameters | None = None,
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        super().__init__()
        if unknown:
            raise TypeError(f"BAUVYaw-v0 got unknown keyword(s) {sorted(unknown)}; valid: {sorted(_KEYWORDS)}")
        self.scenario: Scenario | None = get_scenario(scenario, "BAUVYaw-v0") if scenario is not None else None
        given = {"command": command, "duration": duration, "fin_offset": fin_offset}
        settings = dict(_DEFAULTS)
        if self.scenario is not None:
            settings.update(self.scenario.env_kwargs)
        settings.update({k: v for k, v in given.items() if v is not None})

        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation must be one of {OBSERVATION_MODES}, got {observation!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        require(0.0 < max_bias <= math.pi / 2, "max_bias must be in (0, pi/2] rad", max_bias)
        require(0.0 <= plant_uncertainty < 1.0, "plant_uncertainty must be in [0, 1)", plant_uncertainty)
        require(error_scale > 0.0, "error_scale must be > 0 rad", error_scale)
        require(bias_weight >= 0.0, "bias_weight must be >= 0", bias_weight)
        require(max_heading_error > 0.0, "max_heading_error must be > 0 rad", max_heading_error)
        if plant_factors is not None and plant_uncertainty > 0.0:
            raise ValueError("give plant_factors or plant_uncertainty, not both")
        if plant_factors is not None:
            unknown = sorted(set(plant_factors) - set(PLANT_FACTOR_NAMES))
            if unknown:
                raise ValueError(f"unknown plant factor(s) {unknown}; valid: {list(PLANT_FACTOR_NAMES)}")

        params = parameters if parameters is not None else BAUVParameters()
        changes: dict[str, Any] = {"n_fins": n_fins}
        if settings["fin_offset"] is not None:
            changes["fin_offset"] = float(settings["fin_offset"])
        if fin_frequency is not None:
            changes["fin_frequency"] = fin_frequency
        nominal_params = params.replace(**changes)
        if isinstance(wave, dict):
            wave = WaveDisturbance(**wave)
        if wave is not None and not isinstance(wave, WaveDisturbance):
            raise TypeError(f"wave must be a WaveDisturbance, a dict of its fields or None; got {type(wave).__name__}")

        self.observation_mode = observation
        self.observation_fields = OBSERVATION_FIELDS[observation]
        self.nominal_model = BAUVYawModel(nominal_params, cycles_per_decision)
        self.T = self.nominal_model.T
        self.max_bias = float(max_bias)
        self.control_limit = self.max_bias  # physical control for action = 1 (generic name)
        self.command = make_command(settings["command"])
        self.duration = float(settings["duration"])
        require(
            math.isfinite(self.duration) and self.duration >= self.T,
            f"duration must be >= one decision interval T = {self.T} s",
            self.duration,
        )
        self.n_steps = max(1, int(round(self.duration / self.T)))
        self.plant_uncertainty = float(plant_uncertainty)
        self.plant_factors = dict(plant_factors) if plant_factors is not None else None
        self.wave = wave
        self.error_scale = float(error_scale)
        self.bias_weight = float(bias_weight)
        self.max_heading_error = float(max_heading_error)
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        # Bounds: the command's largest |r|; psi stays within it plus the error bound until
        # termination (plus pi of margin for the terminal step); v and r within the envelope.
        if isinstance(self.command, RandomCommand):
            command_bound = self.command.max_abs(self.duration)
        else:
            command_bound = float(np.max(np.abs(self.command.sequence(self.n_steps, self.T))))
        command_bound = max(command_bound, 1e-3)
        psi_bound = command_bound + self.max_heading_error + math.pi
        bounds = {
            "v": MAX_SWAY_SPEED,
            "r": MAX_YAW_RATE,
            "psi": psi_bound,
            "psi_cmd": command_bound,
            "psi_ref": command_bound,
        }
        high = np.array([bounds[f] for f in self.observation_fields], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)

        self._fixed_true_model: BAUVYawModel | None = None
        if self.plant_factors is not None or wave is not None:
            true_params = nominal_params
            if self.plant_factors:
                true_params = perturb_parameters(nominal_params, self.plant_factors)
            self._fixed_true_model = BAUVYawModel(true_params, cycles_per_decision, wave)
        self.true_model: BAUVYawModel = self._fixed_true_model or self.nominal_model
        self._load_plant(self.true_model)
        self._start_episode(self.command if not isinstance(self.command, RandomCommand) else None)

    # ------------------------------------------------------------------ plant bookkeeping
    def _load_plant(self, model: BAUVYawModel) -> None:
        """Cache the true plant's maps as Python floats: the step is scalar arithmetic."""
        sd = model.sampled_data()
        self._Ad = tuple(float(v) for v in sd.Ad.ravel())
        self._Bd = tuple(float(v) for v in sd.Bd)
        self._du = tuple(float(v) for v in sd.du)
        self._Ew = tuple(float(v) for v in sd.Ew.ravel())
        # Rows for (v, psi) at the interior trapezoidal nodes of the position integral:
        # (a_v0, a_v1, a_v2, b_v, d_v, a_p0, a_p1, a_p2, b_p, d_p, ew_v0, ew_v1, ew_p0, ew_p1).
        self._nodes = tuple(
            tuple(float(c) for c in (*Aj[0], Bj[0], dj[0], *Aj[2], Bj[2], dj[2], *Ej[0], *Ej[2]))
            for Aj, Bj, dj, Ej in sd.node_maps
        )
        self._node_step = self.T / (len(sd.node_maps) + 1)
        self._wave_omega = 2.0 * math.pi * model.wave.frequency if model.wave is not None else 0.0
        self._load_coefficients = info_load_coefficients(model.params)
        self._U = model.params.U

    def _start_episode(self, command: Any) -> None:
        if command is None:  # random command: drawn at reset
            r = np.zeros(self.n_steps + 1)
        else:
            r = command.sequence(self.n_steps, self.T)
        self.episode_command = command
        self._r = r.tolist()
        self._ym = reference_output(r).tolist()
        self._k = 0
        self._v = self._yaw_rate = self._psi = 0.0
        self._X = self._Y = 0.0
        self._last_interval: tuple[np.ndarray, float, float] | None = None
        self._history: list[tuple[float, float, float, float, float]] = [(0.0, 0.0, self._ym[0], 0.0, 0.0)]

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"BAUVYaw-v0 reset takes no options, got {sorted(options)}")
        model, command = draw_episode(
            self.np_random, self.command, self.nominal_model, self.plant_uncertainty, self.wave
        )
        if model is not None:
            self.true_model = model
            self._load_plant(model)
        self._start_episode(command)
        return self._observation(), self._info(0.0, False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = scalar_action(action)
        if a > 1.0 or a < -1.0:
            a = 1.0 if a > 1.0 else -1.0
        # At the stop (float32 rounding of +-1 included): policies clip to the action space
        # themselves, so "saturated" means the bias sits at the limit, not that it was clipped here.
        saturated = abs(a) >= SATURATION_THRESHOLD
        if self._k >= self.n_steps:
            raise RuntimeError("step() called after the episode ended; call reset()")
        beta = a * self.max_bias
        v, r, psi = self._v, self._yaw_rate, self._psi
        k = self._k
        t = k * self.T
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._Ad
        b0, b1, b2 = self._Bd
        d0, d1, d2 = self._du
        nv = a00 * v + a01 * r + a02 * psi + b0 * beta + d0
        nr = a10 * v + a11 * r + a12 * psi + b1 * beta + d1
        npsi = a20 * v + a21 * r + a22 * psi + b2 * beta + d2
        wave = self._wave_omega != 0.0
        if wave:
            s, c = math.sin(self._wave_omega * t), math.cos(self._wave_omega * t)
            w = self._Ew
            nv += w[0] * s + w[1] * c
            nr += w[2] * s + w[3] * c
            npsi += w[4] * s + w[5] * c
        # Position (2.7): trapezoidal rule on the exact states at N equispaced nodes (exact for
        # the fin harmonics, see SampledDataModel.node_maps).
        U = self._U
        cos0, sin0, cos1, sin1 = math.cos(psi), math.sin(psi), math.cos(npsi), math.sin(npsi)
        x_rate = 0.5 * ((U * cos0 - v * sin0) + (U * cos1 - nv * sin1))
        y_rate = 0.5 * ((U * sin0 + v * cos0) + (U * sin1 + nv * cos1))
        for av0, av1, av2, bv, dv, ap0, ap1, ap2, bp, dp, wv0, wv1, wp0, wp1 in self._nodes:
            vj = av0 * v + av1 * r + av2 * psi + bv * beta + dv
            pj = ap0 * v + ap1 * r + ap2 * psi + bp * beta + dp
            if wave:
                vj += wv0 * s + wv1 * c
                pj += wp0 * s + wp1 * c
            cj, sj = math.cos(pj), math.sin(pj)
            x_rate += U * cj - vj * sj
            y_rate += U * sj + vj * cj
        self._X += self._node_step * x_rate
        self._Y += self._node_step * y_rate
        self._last_interval = ((v, r, psi), beta, t)
        self._v, self._yaw_rate, self._psi = nv, nr, npsi
        self._k = k1 = k + 1

        finite = math.isfinite(npsi) and math.isfinite(nv) and math.isfinite(nr)
        reward, terminated = step_outcome(
            npsi - self._ym[k1],
            a,
            nv,
            nr,
            finite,
            self.n_steps - k1,
            self.error_scale,
            self.bias_weight,
            self.max_heading_error,
        )
        truncated = (not terminated) and k1 >= self.n_steps
        if self.render_mode is not None:
            self._history.append((k1 * self.T, npsi, self._ym[k1], self._X, self._Y))
        return self._observation(), float(reward), terminated, truncated, self._info(beta, saturated)

    def _observation(self) -> np.ndarray:
        k = self._k
        if self.observation_mode == "state":
            obs = np.array((self._v, self._yaw_rate, self._psi, self._r[k], self._ym[k]), dtype=np.float32)
        else:
            obs = np.array((self._psi, self._r[k], self._ym[k]), dtype=np.float32)
        # Non-finite only after a non-finite termination (finite states stay far from float32's range).
        if not (math.isfinite(self._v) and math.isfinite(self._yaw_rate) and math.isfinite(self._psi)):
            obs = np.nan_to_num(obs, nan=0.0, posinf=np.finfo(np.float32).max, neginf=np.finfo(np.float32).min)
        return obs

    def _info(self, beta: float, saturated: bool) -> dict[str, Any]:
        k = self._k
        slope, offset = self._load_coefficients
        return step_info(
            k * self.T,
            self._psi,
            self._ym[k],
            self._r[k],
            self._psi - self._ym[k],
            beta,
            saturated,
            tuple(s * beta + o for s, o in zip(slope, offset, strict=True)),
            self._v,
            self._yaw_rate,
            self._X,
            self._Y,
        )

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
        h = np.array(self._history)
        t, psi, ref, X, Y = h.T
        return render_panels(
            [
                Panel([(t, ref / DEG, (200, 60, 60)), (t, psi / DEG, (30, 80, 200))]),
                Panel([(Y, X, (30, 140, 60))], equal_axes=True),
            ]
        )


_KEYWORDS = tuple(name for name in inspect.signature(BAUVYawEnv.__init__).parameters if name not in ("self", "unknown"))


# ---------------------------------------------------------------------- shared with the vector env
# These run on Python floats (the single env) and on numpy arrays of rows (auv_envs.vector), so
# both environments follow one rule and row i of the vector env reproduces a single env.
def episode_draws(command: Any, plant_uncertainty: float) -> int:
    """Number of ``rng.random()`` draws one reset takes: the plant factors (if ``p > 0``), then a
    random command's :attr:`~auv_envs.references.RandomCommand.N_UNIFORMS`."""
    plant = len(PLANT_FACTOR_NAMES) if plant_uncertainty > 0.0 else 0
    return plant + (RandomCommand.N_UNIFORMS if isinstance(command, RandomCommand) else 0)


def true_plant_from_uniforms(
    u: np.ndarray, nominal_model: BAUVYawModel, plant_uncertainty: float, wave: WaveDisturbance | None
) -> BAUVYawModel:
    """The episode's true plant from the uniforms of its factors (:func:`plant_factors_from_uniforms`)."""
    factors = plant_factors_from_uniforms(plant_uncertainty, u)
    true_params = perturb_parameters(nominal_model.params, factors)
    return BAUVYawModel(true_params, nominal_model.cycles_per_decision, wave)


def draw_episode(
    rng: np.random.Generator,
    command: Any,
    nominal_model: BAUVYawModel,
    plant_uncertainty: float,
    wave: WaveDisturbance | None,
) -> tuple[BAUVYawModel | None, Any]:
    """The random draws of one reset, in this order: true-plant factors (if ``p > 0``), then the command.

    One ``rng.random(episode_draws(...))`` call; the vector env reads the same numbers from
    per-row streams. Returns ``(true model or None if the plant is fixed, the episode's command)``.
    """
    u = rng.random(episode_draws(command, plant_uncertainty))
    model = None
    if plant_uncertainty > 0.0:
        model = true_plant_from_uniforms(u[: len(PLANT_FACTOR_NAMES)], nominal_model, plant_uncertainty, wave)
    if isinstance(command, RandomCommand):
        command = command.from_uniforms(u[-RandomCommand.N_UNIFORMS :])
    return model, command


def envelope_bounds(max_heading_error: float) -> tuple[float, float, float]:
    """Bounds of ``(|error|, |v|, |yaw_rate|)`` [rad, m/s, rad/s]: the validity envelope of the
    linearized model; a step that leaves it (or a non-finite state) ends the episode."""
    return (max_heading_error, MAX_SWAY_SPEED, MAX_YAW_RATE)


def step_outcome(
    error: float,
    action: float,
    v: float,
    yaw_rate: float,
    finite: bool,
    steps_left: int,
    error_scale: float,
    bias_weight: float,
    max_heading_error: float,
) -> tuple[float, bool]:
    """``(reward, terminated)`` of a step (see "Rewards" and "Episode End" of :class:`BAUVYawEnv`).

    ``error`` is ``psi[(k+1)T] - y_m[(k+1)T]``, ``v``/``yaw_rate`` the new state, ``finite`` whether
    the new state is finite, ``steps_left`` = ``n_steps - (k+1)``. :func:`batched_step_outcome`
    is the same rule for arrays of rows.
    """
    q = error / error_scale
    reward = -(q * q + bias_weight * action * action)
    e_max, v_max, r_max = envelope_bounds(max_heading_error)
    terminated = (not finite) or abs(error) > e_max or abs(v) > v_max or abs(yaw_rate) > r_max
    if terminated:
        reward = float(early_end_reward(reward, finite, steps_left, max_heading_error / error_scale))
    return reward, terminated


def early_end_reward(reward: Any, finite: Any, steps_left: Any, bound: float) -> Any:
    """The reward of a terminating step: the remaining steps are charged at the error bound's cost
    (``bound = max_heading_error / error_scale``), so ending early never pays; a non-finite step
    itself costs the bound too. Floats or arrays."""
    return np.where(finite, reward, -bound * bound) - bound * bound * steps_left


def batched_step_outcome(
    rows: np.ndarray,
    action: np.ndarray,
    steps_done: np.ndarray,
    n_steps: int,
    error_scale: float,
    bias_weight: float,
    bounds: np.ndarray,
    max_heading_error: float,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """:func:`step_outcome` for ``n`` rows: ``(reward, terminated, any terminated)``.

    ``rows`` is the ``(3, n)`` array of ``(error, v, yaw_rate)``, ``bounds`` the
    :func:`envelope_bounds` as a ``(3, n)`` array (one comparison for all rows; a broadcast
    ``(3, 1)`` costs more), ``steps_done`` the rows' step counts ``k+1`` (``steps_left = n_steps -
    (k+1)`` is formed only if a row terminated). The values equal the float rule's bit for bit.
    """
    error = rows[0]
    # -(w a) a - q q, in place, is the float rule's -(q q + w a a) bit for bit.
    reward = error / error_scale
    reward *= reward
    effort = action * -bias_weight
    effort *= action
    np.subtract(effort, reward, out=reward)
    # NaN fails "<=", so the envelope test also ends the rows whose state is not finite.
    terminated = ~(np.abs(rows) <= bounds).all(axis=0)
    ended = bool(terminated.any())
    if ended:
        finite = np.isfinite(rows).all(axis=0)
        end = early_end_reward(reward, finite, n_steps - steps_done, max_heading_error / error_scale)
        reward = np.where(terminated, end, reward)
    return reward, terminated, ended


def fin_mean_coefficients(params: BAUVParameters, factors: np.ndarray | None = None) -> tuple[Any, Any, Any, Any]:
    """``(F0, F1, M0, M1)``: cycle means ``F = F0 + beta F1`` [N], ``M = M0 + beta M1`` [N m] (2.5).

    The phi_0 = 1 Fourier terms of the net fin force and moment. With ``factors`` (shape
    ``(m, 12)``, columns :data:`~auv_envs.models.bauv.PLANT_FACTOR_NAMES`): arrays for the ``m``
    perturbed copies of ``params`` (the values of ``perturb_parameters``, bit for bit).
    """
    p, n = params, params.n_fins
    f_a, f_b, m_a, m_b = p.f_a[0], p.f_b[0], p.m_a[0], p.m_b[0]
    if factors is not None:
        perturbed = perturbed_parameter_arrays(params, factors)
        f_a, f_b, m_a, m_b = (perturbed[k][:, 0] for k in FIN_VECTORS)
    return (n * f_a, n * f_b, n * (p.fin_offset * f_a + m_a), n * (p.fin_offset * f_b + m_b))


def info_load_coefficients(
    params: BAUVParameters, factors: np.ndarray | None = None
) -> tuple[tuple[Any, Any, Any], tuple[Any, Any, Any]]:
    """``(slope, offset)``: ``info``'s ``(bias_deg, force, moment) = slope * beta + offset``.

    The bias in degrees and the cycle-mean fin force [N] and moment [N m] (2.5), one affine
    formula so that the vector env computes all three for all rows in one product. ``factors``
    as in :func:`fin_mean_coefficients` (entries then are arrays over the plants).
    """
    F0, F1, M0, M1 = fin_mean_coefficients(params, factors)
    return (1.0 / DEG, F1, M1), (0.0, F0, M0)


def step_info(
    time: Any,
    psi: Any,
    reference: Any,
    command: Any,
    error: Any,
    beta: Any,
    saturated: Any,
    loads: tuple[Any, Any, Any],
    v: Any,
    yaw_rate: Any,
    X: Any,
    Y: Any,
) -> dict[str, Any]:
    """The ``info`` dict (keys listed in the class docstring) from the state after a step or reset.

    ``error`` is ``psi - reference``, ``loads`` is ``(bias_deg, force, moment)`` from
    :func:`info_load_coefficients`.
    """
    bias_deg, force, moment = loads
    return {
        "time": time,
        "psi": psi,
        "reference": reference,
        "command": command,
        "error": error,
        "bias": beta,
        "bias_deg": bias_deg,
        "bias_saturated": saturated,
        "force": force,
        "moment": moment,
        "v": v,
        "yaw_rate": yaw_rate,
        "X": X,
        "Y": Y,
    }
