"""The ``DivePlane-v0`` task, defined once: settings, episode draws, plant advance, outcome, observation, info.

The settings record and its limits are in :mod:`auv_envs.tasks.dive_plane_settings` (re-exported here).

Shaped like Gymnasium's functional environments (``gymnasium.experimental.functional.FuncEnv``):
an immutable parameter record (:class:`DivePlaneConfig`, checked once, and the constants derived
from it, :class:`DivePlaneTask`) and pure stage functions of an explicit state. The state is
``x = (w, q, z, theta)`` (four floats, or one ``(4, n)`` array for rows) plus the step counter
``k``, the episode's speed ``U``, its reference ``z_r(kT)`` and the horizontal distance ``X``;
every stage function takes Python floats (the
single env, one row: a NumPy call costs more than the whole float expression) or ``(n,)`` arrays
of rows (the vector env) and evaluates the *same* expression on either. A decision step is

    action -> fin_input (clip, saturation flag, fin angle) -> advance (RK4, fin held)
           -> outcome (reward, terminated, truncated) -> observation, info

and an episode starts with :meth:`DivePlaneTask.episodes` (true plant, speed, depth command
drawn from per-row uniforms, in the order the single env's ``np_random`` gives them).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from auv_envs.display import FigureLayout, FigurePanel
from auv_envs.models.remus import (
    HYDRODYNAMIC_COEFFICIENTS,
    RemusDivePlaneModel,
    RowPlants,
    coefficient_rows,
    perturb_parameters,
    remus_parameters,
    step_interval,
    step_rows,
)
from auv_envs.models.uncertainty import factor_array_from_uniforms
from auv_envs.settings import SettingError
from auv_envs.tasks.dive_plane_settings import (
    DEFAULT_MAX_EPISODE_STEPS,
    ENV_ID,
    MAX_DEPTH_COMMAND,
    MAX_EPISODE_STEPS,
    MAX_SPEED,
    MAX_SUBSTEPS,
    OBSERVATION_HIGH,
    SATURATION_THRESHOLD,
    SENSOR_FIELDS,
    DivePlaneConfig,
    make_config,
)
from auv_envs.tasks.sensors import SensorSpec, episode_keys, sensor_spec, standard_normal_pairs
from auv_envs.trig import cos_sin_from_half_angle
from auv_envs.units import DEG

__all__ = [
    "DEFAULT_MAX_EPISODE_STEPS",
    "MAX_DEPTH_COMMAND",
    "MAX_EPISODE_STEPS",
    "MAX_SPEED",
    "MAX_SUBSTEPS",
    "OBSERVATION_FIELDS",
    "SATURATION_THRESHOLD",
    "SENSOR_FIELDS",
    "FIGURE_LAYOUT",
    "SIGNAL_NAMES",
    "SIGNAL_UNITS",
    "DivePlaneConfig",
    "DivePlaneTask",
    "Episodes",
    "actuate",
    "advance",
    "cos_sin",
    "current_next",
    "current_noise",
    "current_start",
    "distance_step",
    "fin_input",
    "info",
    "interval_current",
    "make_config",
    "observation",
    "outcome",
]

OBSERVATION_FIELDS = ("w", "q", "z", "theta", "z_ref", "U")
#: Which ``info`` keys hold the controlled output, its reference, the error, the physical control
#: [rad] and its saturation flag: read by the generic rollout and metrics code.
SIGNAL_NAMES = {
    "output": "z",
    "reference": "reference",
    "error": "error",
    "control": "fin_angle",
    "saturated": "fin_saturated",
}
#: Units of the signal roles, for reports (the signals themselves are SI/radians).
SIGNAL_UNITS = {"output": "m", "control": "rad"}
#: The episode figure of Figs. 3.2-3.7: (a) plunge displacement, (b) pitch rate, (c) heave velocity,
#: (d) pitch angle, (e) fin angle, (f) the slack input u_n of the constrained design ("control input
#: (rad/s)", recorded from the controller's state) or, without one, the tracking error (Fig. 3.2).
FIGURE_LAYOUT = FigureLayout(
    panels=(
        FigurePanel("(a) depth z (solid), reference (staircase)", "m", ("z",), 1.0, ("reference",)),
        FigurePanel("(b) pitch rate q", "deg/s", ("q",), 1 / DEG),
        FigurePanel("(c) heave velocity w", "m/s", ("w",), 1.0),
        FigurePanel("(d) pitch angle θ", "deg", ("theta",), 1 / DEG),
        FigurePanel("(e) fin angle δ", "deg", ("fin_angle",), 1 / DEG, hold=True),
        (
            FigurePanel("(f) slack input u_n", "rad/s", ("policy.slack_rate",), 1.0, hold=True),
            FigurePanel("(f) tracking error z - z_r", "m", ("error",), 1.0),
        ),
    ),
)


# ----------------------------------------------------------------------------- derived constants
class Episodes(NamedTuple):
    """New episodes of ``m`` rows (:meth:`DivePlaneTask.episodes`)."""

    coefficients: np.ndarray | None  #: true-plant coefficient vectors (m, 19); None: the fixed plant
    factors: np.ndarray | None  #: true-plant factors (m, 14) (None: none drawn)
    U: np.ndarray  #: speeds (m,) [m/s]
    depth: np.ndarray | None  #: constant depth commands (m,) [m] for depth="random", else None
    sensor: np.ndarray | None = None  #: the sensor stage's uniforms (m, sensor.draws) (None: stage off)
    current_key: np.ndarray | None = None  #: noise keys (m,) uint64 of a varying current (None: constant)


class DivePlaneTask:
    """Everything fixed by a :class:`DivePlaneConfig`: nominal and fixed true plant, horizon, spaces.

    It is also what a policy reads of an environment (``baselines.make(name, task)`` builds a
    controller from it, as from ``env.unwrapped``): ``nominal_model``, ``T``, ``control_limit``,
    ``observation_fields``, ``observation_space``, ``action_space``, ``spec``, ``signal_names``
    and ``unwrapped`` (itself). Controllers read only the nominal model; the true plant
    (``fixed_true_model``, :meth:`true_model`) is there for the envs' episodes.
    """

    observation_fields = OBSERVATION_FIELDS
    signal_names = SIGNAL_NAMES
    signal_units = SIGNAL_UNITS
    figure_layout = FIGURE_LAYOUT

    def __init__(self, config: DivePlaneConfig) -> None:
        if not isinstance(config, DivePlaneConfig):
            raise TypeError(f"config must be a DivePlaneConfig, got {type(config).__name__}")
        c = self.config = config
        self.env_id = ENV_ID
        self.speed_range = c.speed_range
        lo, hi = self.speed_range
        params = c.parameters if c.parameters is not None else remus_parameters(c.parameter_set)
        params = params.replace(U=0.5 * (lo + hi))
        if c.neutrally_buoyant:
            params = params.neutrally_buoyant()
        self.nominal_model = RemusDivePlaneModel(params)
        self.parameter_set = c.parameter_set if c.parameters is None else "custom"
        self.T = self.dt = c.dt
        self.substeps = c.substeps
        self.n_steps = c.n_steps
        self.duration = c.duration
        self.max_fin_angle = self.control_limit = c.max_fin_angle  # physical control for action = 1
        self.depth_error_scale, self.fin_weight = c.depth_error_scale, c.fin_weight
        self.max_pitch, self.max_depth_error = c.max_pitch, c.max_depth_error
        #: Cost of a step at the termination bound, charged for every step an early end skips.
        self.bound_cost = (c.max_depth_error / c.depth_error_scale) ** 2 + c.fin_weight
        self.initial_state = c.initial_state
        self.command = c.depth
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBSERVATION_HIGH, OBSERVATION_HIGH, dtype=np.float32)

        true = params
        if c.plant_perturbation is not None:
            true = perturb_parameters(true, perturbation=c.plant_perturbation)
        elif c.plant_factors is not None:
            true = perturb_parameters(true, c.plant_factors)
        self.fixed_true_model = RemusDivePlaneModel(true)
        #: True plants (or speeds) differ per episode.
        self.per_episode_plants = c.plant_uncertainty > 0.0 or hi > lo
        n_factors = len(HYDRODYNAMIC_COEFFICIENTS) if c.plant_uncertainty > 0.0 else 0
        #: Uniform draws one episode takes, in this order: the 14 coefficient factors (if
        #: plant_uncertainty > 0), the speed (if the range is not a point), the depth (depth="random").
        self.draws = n_factors + (1 if hi > lo else 0) + (1 if self.command == "random" else 0)
        #: The depth command's samples z_r(kT), k = 0..n_steps, if it is one sequence for every
        #: episode (read-only); None for constant commands (a number, or drawn per episode).
        self.reference_sequence = None if _is_constant(self.command) else self._sequence(self.command)
        #: The sensor stage (noise, bias, delay of the measured fields); its uniforms follow the others.
        self.sensor: SensorSpec = sensor_spec(
            SENSOR_FIELDS, c.sensor_noise or {}, c.sensor_bias or {}, c.measurement_delay
        )
        self.draws += self.sensor.draws if self.sensor.active else 0
        #: Actuator stage: largest fin change per interval [rad] (None: no limit), the servo's
        #: decay exp(-dt / tau) over an interval (None: no servo lag).
        self.fin_step_limit = None if c.fin_rate_limit is None else c.fin_rate_limit * c.dt
        self.servo_decay = math.exp(-c.dt / c.fin_time_constant) if c.fin_time_constant > 0.0 else None
        self.actuator_active = self.fin_step_limit is not None or self.servo_decay is not None
        #: Earth-frame current (horizontal, vertical) [m/s] or None.
        self.current = c.current
        #: Slowly varying current: the stationary standard deviations (horizontal, vertical) [m/s]
        #: of its first-order Gauss-Markov deviation from ``current`` (None: constant), the decay
        #: exp(-dt / tau) over an interval and the innovation gains sigma sqrt(1 - decay^2); the
        #: noise key is the episode's last uniform.
        self.current_variation = c.current_variation
        if c.current_variation is not None:
            self.current_decay = math.exp(-c.dt / c.current_time_constant)
            root = math.sqrt(-math.expm1(-2.0 * c.dt / c.current_time_constant))  # 1 - decay^2, accurately
            self.current_gains = (root * c.current_variation[0], root * c.current_variation[1])
            self.draws += 1

    @property
    def unwrapped(self) -> DivePlaneTask:
        return self

    @property
    def spec(self) -> gym.envs.registration.EnvSpec | None:
        """The registered spec of ``DivePlane-v0`` (None if not registered)."""
        return gym.registry.get(ENV_ID)

    def _sequence(self, command: Any) -> np.ndarray:
        r = np.asarray(command.sequence(self.n_steps, self.T), dtype=float)
        if r.shape != (self.n_steps + 1,) or not np.all(np.abs(r) <= MAX_DEPTH_COMMAND):
            raise SettingError(
                f"depth command sequence must have {self.n_steps + 1} finite entries within +-{MAX_DEPTH_COMMAND} m, "
                f"got shape {r.shape}"
            )
        r.flags.writeable = False
        return r

    def episodes(self, u: np.ndarray) -> Episodes:
        """New episodes from the uniforms ``u`` ``(m, draws)`` (one row per episode, drawn as
        ``rng.random``; values ``low + (high - low) u``, as ``rng.uniform`` gives them)."""
        j = 0
        factors = None
        if self.config.plant_uncertainty > 0.0:
            j = len(HYDRODYNAMIC_COEFFICIENTS)
            factors = factor_array_from_uniforms(self.config.plant_uncertainty, u[:, :j])
        lo, hi = self.speed_range
        U = np.full(len(u), lo)
        if hi > lo:
            U = lo + (hi - lo) * u[:, j]
            j += 1
        coefficients = None
        if self.per_episode_plants:
            base = self.nominal_model.params if factors is not None else self.fixed_true_model.params
            coefficients = coefficient_rows(base, factors, U)
        depth = None
        if self.command == "random":  # a constant depth per episode
            d = self.config.depth_range
            depth = -d + (d - -d) * u[:, j]
            j += 1
        sensor = None
        if self.sensor.active:
            sensor = u[:, j : j + self.sensor.draws]
            j += self.sensor.draws
        key = episode_keys(u[:, j]) if self.current_variation is not None else None
        return Episodes(coefficients, factors, U, depth, sensor, key)

    def true_model(self, factors: np.ndarray | None, U: float) -> RemusDivePlaneModel:
        """The true plant of an episode with ``factors`` (14,) (None: the fixed one) at speed ``U``."""
        if factors is None:
            params = self.fixed_true_model.params
        else:
            params = perturb_parameters(
                self.nominal_model.params, dict(zip(HYDRODYNAMIC_COEFFICIENTS, factors.tolist(), strict=True))
            )
        return RemusDivePlaneModel(params.replace(U=float(U)))


def _is_constant(command: Any) -> bool:
    return isinstance(command, float | str)


# ----------------------------------------------------------------------------- stages (floats or rows)
def fin_input(task: DivePlaneTask, a: Any) -> tuple[Any, Any, Any]:
    """The normalized action ``a`` clipped to [-1, 1], the fin angle [rad] and the saturation flag."""
    saturated = (a >= SATURATION_THRESHOLD) | (a <= -SATURATION_THRESHOLD)
    if isinstance(a, float):
        a = 1.0 if a > 1.0 else (-1.0 if a < -1.0 else a)
    else:
        a = np.minimum(np.maximum(a, -1.0), 1.0)
    return a, a * task.max_fin_angle, saturated


def actuate(task: DivePlaneTask, command: Any, previous: Any) -> tuple[Any, Any]:
    """The fin angle applied over the next interval [rad] and the rate-limited flag, from the
    commanded angle and the angle applied over the previous interval (the actuator stage).

    Servo (``fin_time_constant`` tau > 0): the exact first-order response over one interval T to
    the held command, ``command + (previous - command) exp(-T / tau)``, sampled at the interval's
    end and held over the next one. Rate limit (``fin_rate_limit`` R): the change from
    ``previous`` is clipped to +-R T. Only called when the actuator stage is on.
    """
    target = command
    if task.servo_decay is not None:
        target = command + (previous - command) * task.servo_decay
    limit = task.fin_step_limit
    if limit is None:
        return target, (target != target)  # never limited (False, or an all-False array)
    change = target - previous
    limited = (change > limit) | (change < -limit)
    if isinstance(change, float):
        change = limit if change > limit else (-limit if change < -limit else change)
    else:
        change = np.minimum(np.maximum(change, -limit), limit)
    return previous + change, limited


def advance(task: DivePlaneTask, x: Any, delta: Any, plant: Any, current: tuple | None) -> Any:
    """The state after one control interval of RK4 with the fin angle ``delta`` held: ``x`` four
    floats and ``plant`` the 19 coefficients as floats (one row), or ``x`` one ``(4, n)`` array and
    ``plant`` a :class:`~auv_envs.models.remus.RowPlants` (rows). ``current`` is the interval's
    earth-frame water velocity ``(u_c, w_c)`` (:func:`interval_current`; None: still water). Every
    other stage unpacks ``w, q, z, theta = x`` and so takes either."""
    step = step_rows if isinstance(plant, RowPlants) else step_interval
    x = step(x, delta, task.T, task.substeps, plant)
    if current is not None:
        # An irrotational earth-frame current (u_c, w_c), constant over the interval: the state's w
        # and U are relative to the water (Fossen's relative-velocity form, exact for a constant
        # current; for a slowly varying one the current's acceleration is neglected), and the depth
        # rate gains w_c (zdot = w cos theta - U sin theta + w_c). z does not feed back into the
        # dynamics, so the drift w_c T is added exactly after the step.
        drift = current[1] * task.T
        if isinstance(x, tuple):
            return (x[0], x[1], x[2] + drift, x[3])
        x[2] += drift
    return x


# ----------------------------------------------------------------------------- varying current
def current_noise(keys: np.ndarray, steps: Any) -> np.ndarray:
    """The standard normal pairs (float64, ``(2, ...)``: horizontal, vertical) driving a varying
    current at ``steps`` of the episodes ``keys`` (the sensor stage's counter-based generator)."""
    return standard_normal_pairs(keys, steps).astype(float)


def current_start(task: DivePlaneTask, noise: tuple) -> tuple[Any, Any]:
    """The deviation ``d_0 = sigma n_0`` of the first interval (stationary start), from step 0's normals."""
    su, sw = task.current_variation
    return su * noise[0], sw * noise[1]


def current_next(task: DivePlaneTask, deviation: tuple, noise: tuple) -> tuple[Any, Any]:
    """``d_{k+1} = a d_k + sigma sqrt(1 - a^2) n_{k+1}``: the exact first-order Gauss-Markov
    (Ornstein-Uhlenbeck) update over one interval, per component (floats or rows)."""
    a, (gu, gw) = task.current_decay, task.current_gains
    return a * deviation[0] + gu * noise[0], a * deviation[1] + gw * noise[1]


def interval_current(task: DivePlaneTask, deviation: tuple | None) -> tuple | None:
    """The water velocity ``(u_c, w_c)`` [m/s] held over an interval: ``current`` plus the varying
    current's ``deviation`` (None: the constant ``current``, None for still water)."""
    if deviation is None:
        return task.current
    mu, mw = task.current if task.current is not None else (0.0, 0.0)
    return mu + deviation[0], mw + deviation[1]


def cos_sin(theta: Any) -> tuple[Any, Any]:
    """``(cos theta, sin theta)`` of a float (math) or of an array of rows (one ``tan``)."""
    if isinstance(theta, float):
        return math.cos(theta), math.sin(theta)
    c, s = np.empty_like(theta), np.empty_like(theta)
    cos_sin_from_half_angle(0.5 * theta, c, s)
    return c, s


def distance_step(
    task: DivePlaneTask, X: Any, U: Any, w0: Any, cs0: tuple, w1: Any, cs1: tuple, current: tuple | None
) -> Any:
    """Earth-fixed horizontal distance after a step: speed ``U cos(theta) + w sin(theta)``,
    trapezoidal rule between the step's ends (a diagnostic, for the track figure), plus the
    interval's horizontal current drift ``u_c T``."""
    X = X + 0.5 * task.T * (U * cs0[0] + w0 * cs0[1] + U * cs1[0] + w1 * cs1[1])
    return X if current is None else X + current[0] * task.T


def outcome(task: DivePlaneTask, x: tuple, r: Any, a: Any, k: Any) -> tuple[Any, Any, Any]:
    """Reward, terminated and truncated of the step that reached state ``x`` at step ``k`` with
    the clipped action ``a`` and the reference ``r = z_r(kT)``.

    ``reward = -[(e / depth_error_scale)^2 + fin_weight a^2]``, ``e = z - r``; terminated for
    ``|theta| > max_pitch``, ``|e| > max_depth_error`` or a non-finite state (or reward), and then the
    remaining ``n_steps - k`` steps are charged at the bound's cost (ending early never pays);
    truncated at ``k = n_steps``.
    """
    w, q, z, th = x
    err = z - r
    e = err / task.depth_error_scale
    reward = -(e * e + task.fin_weight * a * a)
    s = w + q + th + reward  # z enters through the reward
    nonfinite = (s - s) != 0.0  # inf or NaN anywhere (also an overflowing reward) makes s - s NaN
    terminated = nonfinite | (abs(th) > task.max_pitch) | (abs(err) > task.max_depth_error)
    bound = task.bound_cost
    if isinstance(terminated, bool):
        if terminated:
            reward = (-bound if nonfinite else reward) - bound * (task.n_steps - k)
        return reward, terminated, (not terminated) and k >= task.n_steps
    if terminated.any():
        reward = np.where(terminated, np.where(nonfinite, -bound, reward) - bound * (task.n_steps - k), reward)
    return reward, terminated, ~terminated & (k >= task.n_steps)


def observation(x: tuple, r: Any, U: Any) -> np.ndarray:
    """``(w, q, z, theta, z_ref, U)`` as float32, shape ``(6,)`` (floats) or ``(n, 6)`` (rows),
    clipped into the observation box (NaN as 0) if a state left it (only after a runaway end)."""
    w, q, z, th = x
    inside = (abs(w) < 20.0) & (abs(q) < 20.0) & (abs(z) < 1e4) & (abs(th) < np.pi)  # False for NaN too
    if inside is True or (inside is not False and inside.all()):
        obs = np.array((w, q, z, th, r, U), dtype=np.float32)
    else:  # clipped before the float32 cast, which would overflow
        obs = np.array((w, q, z, th, r, U))
        high = OBSERVATION_HIGH.astype(float).reshape((6,) + (1,) * (obs.ndim - 1))
        obs = np.clip(np.nan_to_num(obs, nan=0.0), -high, high).astype(np.float32)
    return obs if obs.ndim == 1 else np.ascontiguousarray(obs.T)


def info(
    task: DivePlaneTask,
    k: Any,
    x: tuple,
    r: Any,
    delta: Any,
    saturated: Any,
    U: Any,
    X: Any,
    command: Any = None,
    limited: Any = None,
    current: tuple | None = None,
) -> dict[str, Any]:
    """The ``info`` fields of a state (SI units and radians; ``fin_angle_deg`` in degrees): the true
    state, whatever the sensor stage makes of it. With the actuator stage on, ``fin_angle`` is the
    applied angle, ``fin_command`` the commanded one and ``fin_rate_limited`` the rate limit's flag.
    With a varying current, ``current_u`` and ``current_w`` [m/s] are the water velocity from this
    sample on (held over the next interval)."""
    w, q, z, th = x
    out = {
        "time": k * task.T,
        "z": z,
        "reference": r,
        "error": z - r,
        "fin_angle": delta,
        "fin_angle_deg": delta / DEG,
        "fin_saturated": saturated,
        "w": w,
        "q": q,
        "theta": th,
        "U": U,
        "X": X,
    }
    if command is not None:
        out["fin_command"] = command
        out["fin_rate_limited"] = limited
    if task.current_variation is not None:
        out["current_u"], out["current_w"] = current
    return out
