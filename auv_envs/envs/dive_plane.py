"""``DivePlane-v0``: depth control of the REMUS AUV with its stern plane (thesis chapter 3)."""

from __future__ import annotations

import inspect
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from auv_envs.envs.validation import require, scalar_action
from auv_envs.models.remus import (
    HYDRODYNAMIC_COEFFICIENTS,
    PARAMETER_SETS,
    RemusDivePlaneModel,
    RemusParameters,
    coefficient_factors_from_uniforms,
    dynamics_coefficients,
    perturb_parameters,
    remus_parameters,
    step_interval,
)
from auv_envs.references import make_command
from auv_envs.rendering import Panel, render_panels
from auv_envs.scenarios import Scenario, get_scenario

__all__ = ["DivePlaneEnv", "episode_draws", "episode_from_uniforms"]

DEG = math.pi / 180.0
OBSERVATION_FIELDS = ("w", "q", "z", "theta", "z_ref", "U")
# Finite observation bounds (the env checkers warn about infinite ones). Depth commands are
# limited to +-MAX_DEPTH_COMMAND and |e| <= max_depth_error <= MAX_DEPTH_COMMAND while running, so
# |z| < 2e3 m; |theta| <= max_pitch <= pi/2 while running; w and q stay far below 20 (the
# quadratic drag limits them, e.g. |q| < 1 rad/s at 90 deg of fin). Values outside (only at a
# non-finite or runaway termination) are clipped into the box.
MAX_DEPTH_COMMAND = 1000.0
MAX_SPEED = 20.0
_OBS_HIGH = np.array([20.0, 20.0, 1e4, np.pi, 1e4, MAX_SPEED], dtype=np.float32)
_PERTURBATION_KEYS = ("plant_perturbation", "plant_factors", "plant_uncertainty")
# |action| at or above this counts as "fin at its stop" (float32 rounding of +-1 included).
_SATURATION_THRESHOLD = 1.0 - 1e-6

# Settings a scenario or the caller may give; None in the signature means "not given"
# (then the scenario's value, then this default).
_DEFAULTS: dict[str, Any] = {
    "depth": "random",
    "depth_range": 3.0,
    "speed": 2.0,
    "duration": 60.0,
    "dt": 0.05,
    "integration_step": 0.02,
    "max_fin_angle": 20.0 * DEG,
    "parameter_set": "thesis",
    "neutrally_buoyant": False,
    "plant_perturbation": None,
    "plant_factors": None,
    "plant_uncertainty": 0.0,
    "initial_state": None,
    "depth_error_scale": 1.0,
    "fin_weight": 0.1,
    "max_pitch": 60.0 * DEG,
    "max_depth_error": 10.0,
}


class DivePlaneEnv(gym.Env):
    """Dive-plane (depth) control of the REMUS AUV with the stern fin (thesis chapter 3).

    ## Description
    The vehicle moves at constant forward speed U (2 m/s by default). Its heave velocity w,
    pitch rate q, depth z (positive down) and pitch angle theta obey the nonlinear heave-pitch
    equations (3.1) of Prestero's REMUS model with the parameters of Appendix I; weight and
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
    | parameter_set      | ``"thesis"``   | ``"thesis"`` (Appendix I) or ``"prestero2001"`` (Z_uudelta = -9.64) |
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
    | render_mode        | None           | ``"rgb_array"``: depth vs command, fin angle, X-depth track     |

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
    #: Which ``info`` keys hold the controlled output, its reference, the error, the physical
    #: control [rad] and its saturation flag: read by the generic rollout and metrics code.
    signal_names = {
        "output": "z",
        "reference": "reference",
        "error": "error",
        "control": "fin_angle",
        "saturated": "fin_saturated",
    }
    observation_fields = OBSERVATION_FIELDS

    def __init__(
        self,
        *,
        scenario: str | None = None,
        depth: Any = None,
        depth_range: float | None = None,
        speed: float | tuple[float, float] | None = None,
        duration: float | None = None,
        dt: float | None = None,
        integration_step: float | None = None,
        max_fin_angle: float | None = None,
        parameter_set: str | None = None,
        neutrally_buoyant: bool | None = None,
        plant_perturbation: float | None = None,
        plant_factors: dict[str, float] | None = None,
        plant_uncertainty: float | None = None,
        initial_state: Any = None,
        depth_error_scale: float | None = None,
        fin_weight: float | None = None,
        max_pitch: float | None = None,
        max_depth_error: float | None = None,
        parameters: RemusParameters | None = None,
        render_mode: str | None = None,
        **unknown: Any,
    ) -> None:
        super().__init__()
        if unknown:
            raise TypeError(f"DivePlane-v0 got unknown keyword(s) {sorted(unknown)}; valid: {sorted(_KEYWORDS)}")
        self.scenario: Scenario | None = get_scenario(scenario, "DivePlane-v0") if scenario is not None else None
        given = {k: v for k, v in locals().items() if k in _DEFAULTS and v is not None}
        s = dict(_DEFAULTS)
        if self.scenario is not None:
            bad = sorted(set(self.scenario.env_kwargs) - set(_DEFAULTS))
            if bad:
                raise ValueError(f"scenario {self.scenario.name!r} sets unknown keyword(s) {bad}")
            scenario_kwargs = dict(self.scenario.env_kwargs)
            if any(k in given for k in _PERTURBATION_KEYS):  # the caller's perturbation replaces the scenario's
                for k in _PERTURBATION_KEYS:
                    scenario_kwargs.pop(k, None)
            s.update(scenario_kwargs)
        s.update(given)

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        for name, low, high in (
            ("dt", 0.0, 10.0),
            ("integration_step", 0.0, 1.0),
            ("max_fin_angle", 0.0, math.pi / 2),
            ("depth_error_scale", 0.0, math.inf),
            ("max_pitch", 0.0, math.pi / 2),
            ("max_depth_error", 0.0, MAX_DEPTH_COMMAND),
            ("depth_range", 0.0, MAX_DEPTH_COMMAND),
        ):
            require(
                _is_number(s[name]) and low < s[name] <= high, f"{name} must be a number in ({low}, {high}]", s[name]
            )
        require(_is_number(s["fin_weight"]) and s["fin_weight"] >= 0.0, "fin_weight must be >= 0", s["fin_weight"])
        u = s["plant_uncertainty"]
        require(_is_number(u) and 0.0 <= u < 1.0, "plant_uncertainty must be in [0, 1)", u)
        n_perturb = (s["plant_perturbation"] is not None) + (s["plant_factors"] is not None) + (u > 0.0)
        if n_perturb > 1:
            raise ValueError("give at most one of plant_perturbation, plant_factors, plant_uncertainty")
        if s["plant_factors"] is not None:
            bad = sorted(set(s["plant_factors"]) - set(HYDRODYNAMIC_COEFFICIENTS))
            if bad:
                raise ValueError(f"unknown plant factor(s) {bad}; valid: {list(HYDRODYNAMIC_COEFFICIENTS)}")
        if s["parameter_set"] not in PARAMETER_SETS:
            raise ValueError(f"parameter_set must be one of {list(PARAMETER_SETS)}, got {s['parameter_set']!r}")
        if not isinstance(s["neutrally_buoyant"], bool | np.bool_):
            raise TypeError(f"neutrally_buoyant must be a bool, got {s['neutrally_buoyant']!r}")
        if parameters is not None and not isinstance(parameters, RemusParameters):
            raise TypeError(f"parameters must be RemusParameters or None, got {type(parameters).__name__}")

        self.speed_range = _speed_range(s["speed"])
        params = parameters if parameters is not None else remus_parameters(s["parameter_set"])
        nominal_U = 0.5 * (self.speed_range[0] + self.speed_range[1])
        params = params.replace(U=nominal_U)
        if s["neutrally_buoyant"]:
            params = params.neutrally_buoyant()
        self.nominal_model = RemusDivePlaneModel(params)
        self.parameter_set = s["parameter_set"] if parameters is None else "custom"
        self.neutrally_buoyant = bool(s["neutrally_buoyant"])

        self.T = float(s["dt"])
        self.dt = self.T
        self.integration_step = float(s["integration_step"])
        self.substeps = max(1, math.ceil(self.T / self.integration_step - 1e-9))
        self.max_fin_angle = float(s["max_fin_angle"])
        self.control_limit = self.max_fin_angle  # physical control for action = 1 (generic name)
        self.duration = float(s["duration"])
        require(
            _is_number(self.duration) and math.isfinite(self.duration) and self.duration >= self.T,
            f"duration must be >= one control interval dt = {self.T} s",
            self.duration,
        )
        self.n_steps = max(1, int(round(self.duration / self.T)))
        self.depth_range = float(s["depth_range"])
        self.command = _depth_command(s["depth"])
        self.plant_perturbation = None if s["plant_perturbation"] is None else float(s["plant_perturbation"])
        self.plant_factors = dict(s["plant_factors"]) if s["plant_factors"] is not None else None
        self.plant_uncertainty = float(u)
        self.initial_state = _initial_state(s["initial_state"])
        self.depth_error_scale = float(s["depth_error_scale"])
        self.fin_weight = float(s["fin_weight"])
        self.max_pitch = float(s["max_pitch"])
        self.max_depth_error = float(s["max_depth_error"])
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_HIGH, _OBS_HIGH, dtype=np.float32)

        true_params = self.nominal_model.params
        if self.plant_perturbation is not None:
            true_params = perturb_parameters(true_params, perturbation=self.plant_perturbation)
        elif self.plant_factors is not None:
            true_params = perturb_parameters(true_params, self.plant_factors)
        self._fixed_true_params = true_params
        self.true_model = RemusDivePlaneModel(true_params)
        self._load_plant(true_params, nominal_U)
        self._start_episode(self.command if not isinstance(self.command, str) else 0.0)

    # ------------------------------------------------------------------ plant bookkeeping
    def _load_plant(self, params: RemusParameters, U: float) -> None:
        """Cache the true plant's coefficients as Python floats: the step is scalar arithmetic."""
        self._c = tuple(float(v) for v in dynamics_coefficients(params, U))
        self._U = float(U)

    def _start_episode(self, command: Any) -> None:
        if isinstance(command, int | float):
            r = np.full(self.n_steps + 1, float(command))
        else:
            r = np.asarray(command.sequence(self.n_steps, self.T), dtype=float)
            if r.shape != (self.n_steps + 1,) or not np.all(np.abs(r) <= MAX_DEPTH_COMMAND):
                raise ValueError(
                    f"depth command sequence must have {self.n_steps + 1} finite entries within +-{MAX_DEPTH_COMMAND} m"
                )
        self.episode_command = command
        r.flags.writeable = False
        self.reference_sequence = r  # r(kT), k = 0..n_steps [m] (read by the vector env)
        self._r = r.tolist()  # the scalar step indexes a list
        self._k = 0
        self._done = False
        self._w, self._q, self._z, self._theta = self.initial_state
        self._X = 0.0
        self._history: list[tuple[float, float, float, float, float]] = [(0.0, self._z, self._r[0], 0.0, self._X)]

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"DivePlane-v0 reset takes no options, got {sorted(options)}")
        u = self.np_random.random((1, episode_draws(self.plant_uncertainty, self.speed_range, self.command)))
        params, U, depth = episode_from_uniforms(u, self)
        lo, hi = self.speed_range
        if self.plant_uncertainty > 0.0 or hi > lo:  # a new true plant per episode
            true_params = self._fixed_true_params if params is None else params[0]
            self.true_model = RemusDivePlaneModel(true_params.replace(U=float(U[0])))
            self._load_plant(true_params, float(U[0]))
        self._start_episode(self.command if depth is None else float(depth[0]))
        return self._observation(), self._info(0.0, False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = scalar_action(action)
        saturated = a >= _SATURATION_THRESHOLD or a <= -_SATURATION_THRESHOLD
        if a > 1.0:
            a = 1.0
        elif a < -1.0:
            a = -1.0
        if self._done:
            raise RuntimeError("step() called after the episode ended (terminated or truncated); call reset()")
        delta = a * self.max_fin_angle
        w0, th0 = self._w, self._theta
        w, q, z, th = step_interval((w0, self._q, self._z, th0), delta, self.T, self.substeps, self._c)
        U = self._U
        # Earth-fixed horizontal speed U cos(theta) + w sin(theta), trapezoidal rule (diagnostic).
        self._X += 0.5 * self.T * (U * math.cos(th0) + w0 * math.sin(th0) + U * math.cos(th) + w * math.sin(th))
        self._w, self._q, self._z, self._theta = w, q, z, th
        self._k = k1 = self._k + 1

        err = z - self._r[k1]
        e = err / self.depth_error_scale
        reward = -(e * e + self.fin_weight * a * a)
        finite = math.isfinite(w) and math.isfinite(q) and math.isfinite(z) and math.isfinite(th)
        terminated = (not finite) or abs(th) > self.max_pitch or abs(err) > self.max_depth_error
        if terminated:  # charge the remaining steps at the bound's cost: ending early never pays
            bound = (self.max_depth_error / self.depth_error_scale) ** 2 + self.fin_weight
            reward = (reward if finite else -bound) - bound * (self.n_steps - k1)
        truncated = (not terminated) and k1 >= self.n_steps
        self._done = terminated or truncated
        if self.render_mode is not None:
            self._history.append((k1 * self.T, z, self._r[k1], delta, self._X))
        return self._observation(), float(reward), terminated, truncated, self._info(delta, saturated)

    def _observation(self) -> np.ndarray:
        w, q, z, th = self._w, self._q, self._z, self._theta
        obs = np.array((w, q, z, th, self._r[self._k], self._U), dtype=np.float32)
        if not (abs(w) < 20.0 and abs(q) < 20.0 and abs(z) < 1e4 and abs(th) < np.pi):  # false for NaN too
            obs = np.clip(np.nan_to_num(obs, nan=0.0), -_OBS_HIGH, _OBS_HIGH)
        return obs

    def _info(self, delta: float, saturated: bool) -> dict[str, Any]:
        k = self._k
        return {
            "time": k * self.T,
            "z": self._z,
            "reference": self._r[k],
            "error": self._z - self._r[k],
            "fin_angle": delta,
            "fin_angle_deg": delta / DEG,
            "fin_saturated": saturated,
            "w": self._w,
            "q": self._q,
            "theta": self._theta,
            "U": self._U,
            "X": self._X,
        }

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


_KEYWORDS = tuple(
    name for name in inspect.signature(DivePlaneEnv.__init__).parameters if name not in ("self", "unknown")
)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)


def _speed_range(speed: Any) -> tuple[float, float]:
    if _is_number(speed):
        lo = hi = float(speed)
    else:
        try:
            lo, hi = (float(v) for v in speed)
        except (TypeError, ValueError):
            raise ValueError(f"speed must be a number [m/s] or a (low, high) pair, got {speed!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi <= MAX_SPEED):
        raise ValueError(f"speed must satisfy 0 < low <= high <= {MAX_SPEED} (m/s), got {speed!r}")
    return lo, hi


# ---------------------------------------------------------------------- shared with the vector env
def episode_draws(plant_uncertainty: float, speed_range: tuple[float, float], command: Any) -> int:
    """Number of ``rng.random()`` draws one reset takes, in this order: the 14 coefficient
    factors (if ``plant_uncertainty > 0``), the speed (if the range is not a point), the depth
    (``depth="random"``)."""
    lo, hi = speed_range
    factors = len(HYDRODYNAMIC_COEFFICIENTS) if plant_uncertainty > 0.0 else 0
    return factors + (1 if hi > lo else 0) + (1 if isinstance(command, str) else 0)


def episode_from_uniforms(
    u: np.ndarray, env: DivePlaneEnv
) -> tuple[list[RemusParameters] | None, np.ndarray, np.ndarray | None]:
    """Episodes of ``env``'s settings from the :func:`episode_draws` uniforms ``u``, shape
    ``(m, count)`` (one row per episode; values ``low + (high - low) u``, as ``rng.uniform``).

    Returns the true parameters per episode (None: the fixed true plant), the speeds U [m/s]
    ``(m,)`` and, for ``depth="random"``, the constant depth commands [m] ``(m,)`` (else None).
    """
    j = 0
    params = None
    if env.plant_uncertainty > 0.0:
        j = len(HYDRODYNAMIC_COEFFICIENTS)
        params = [
            perturb_parameters(env.nominal_model.params, coefficient_factors_from_uniforms(env.plant_uncertainty, row))
            for row in u[:, :j]
        ]
    lo, hi = env.speed_range
    U = np.full(len(u), lo)
    if hi > lo:
        U = lo + (hi - lo) * u[:, j]
        j += 1
    depth = None
    if isinstance(env.command, str):  # "random": a constant depth per episode
        d = env.depth_range
        depth = -d + (d - -d) * u[:, j]
    return params, U, depth


def _depth_command(depth: Any) -> Any:
    if isinstance(depth, str):
        if depth != "random":
            raise ValueError(f"depth must be a number [m], 'random', a command or a dict; got {depth!r}")
        return depth
    if _is_number(depth):
        require(abs(depth) <= MAX_DEPTH_COMMAND, f"depth must be finite, within +-{MAX_DEPTH_COMMAND} m", depth)
        return float(depth)
    if isinstance(depth, dict):
        return make_command(depth)
    if callable(getattr(depth, "sequence", None)):
        return depth
    raise TypeError(f"depth must be a number [m], 'random', a command with sequence(n, T) or a dict; got {depth!r}")


def _initial_state(x0: Any) -> tuple[float, float, float, float]:
    if x0 is None:
        return (0.0, 0.0, 0.0, 0.0)
    arr = np.asarray(x0, dtype=float)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"initial_state must be 4 finite numbers (w, q, z, theta), got {x0!r}")
    return tuple(float(v) for v in arr)  # type: ignore[return-value]
