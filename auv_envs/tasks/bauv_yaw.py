"""The ``BAUVYaw-v0`` task, defined once: settings, draws, plant advance, reward, termination, observation, info.

The settings record and its limits are in :mod:`auv_envs.tasks.bauv_yaw_settings` (re-exported here).

The shape follows Gymnasium's functional environments (``initial``, ``transition``,
``observation``, ``reward``, ``terminal`` as functions of an explicit state and an immutable
parameter record), with NumPy rows instead of ``vmap``:

* :class:`BAUVYawConfig`: the settings record (validated once), from keywords or a scenario;
* :class:`BAUVYawTask`: the constants derived from it (nominal model, ``T``, spaces, fixed true
  plant); it is also what policies read (``env.unwrapped``-like: ``nominal_model``, ``T``,
  ``max_bias``, ``control_limit``, ``observation_fields``, spaces, ``spec``, ``signal_names``);
* :func:`episode_draw_count`, :func:`split_draws`, :func:`drawn_plant_maps`: the per-episode
  draws (true-plant factors, then the command) from a row's uniform stream;
* :class:`PlantMaps` and :mod:`auv_envs.tasks.bauv_yaw_rows`: the rows' state and the plant
  advance (the exact sampled-data model (4.6) and the position nodes as one fused map, the
  position quadrature (2.7), the reference model ``y_m[k+1] = r[k]``);
* :func:`applied_action`, :func:`step_outcome`, :func:`step_info`: the actuator limit, the
  reward and termination rule and the ``info`` fields, written with operators so that one row
  evaluates them on Python floats and many rows on arrays.

The single env (:class:`~auv_envs.envs.bauv_yaw.BAUVYawEnv`) is the one-row case, the vector
env (:class:`~auv_envs.vector.bauv_yaw.BAUVYawVectorEnv`) the ``n``-row case; neither restates
a rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.envs.registration import spec as registered_spec

from auv_envs.display import FigureLayout, FigurePanel
from auv_envs.models.bauv import (
    FIN_VECTORS,
    PLANT_FACTOR_NAMES,
    BAUVParameters,
    BAUVYawModel,
    net_fin_load,
    perturb_parameters,
)
from auv_envs.models.bauv_batched import batched_node_maps
from auv_envs.models.uncertainty import factor_array_from_uniforms
from auv_envs.references import Command, RandomCommand
from auv_envs.tasks.bauv_yaw_settings import (
    ENV_ID,
    MAX_STEPS,
    OBSERVATION_FIELDS,
    SENSOR_FIELDS,
    BAUVYawConfig,
)
from auv_envs.tasks.sensors import SensorSpec, sensor_spec
from auv_envs.units import DEG

__all__ = [
    "BETA",
    "CMD",
    "ENV_ID",
    "ERR",
    "INPUT_ROWS",
    "MAP_INPUTS",
    "OBSERVATION_ROWS",
    "ONE",
    "PSI",
    "REF",
    "R",
    "V",
    "MAX_STEPS",
    "OBSERVATION_FIELDS",
    "SATURATION_THRESHOLD",
    "SENSOR_FIELDS",
    "FIGURE_LAYOUT",
    "SIGNAL_NAMES",
    "SIGNAL_UNITS",
    "BAUVYawConfig",
    "BAUVYawTask",
    "PlantMaps",
    "applied_action",
    "clip_observation",
    "drawn_plant_maps",
    "episode_draw_count",
    "limit_bias",
    "model_plant_maps",
    "split_draws",
    "step_info",
    "step_outcome",
]

MAX_SWAY_SPEED = 5.0  # m/s
MAX_YAW_RATE = 5.0  # rad/s
#: How far the observation bounds of the measured fields lie beyond what a running episode can
#: reach (|v|, |r| <= the envelope, |psi| <= command bound + max_heading_error): the room for the
#: terminating step and for the sensor stage's error.
OBSERVATION_MARGIN = {"v": MAX_SWAY_SPEED, "r": MAX_YAW_RATE, "psi": math.pi}
SATURATION_THRESHOLD = 1.0 - 1e-6  # |action| at or above this: the bias is at max_bias
#: Which ``info`` keys hold the controlled output, its reference, the error, the physical control
#: [rad] and its saturation flag: read by the generic rollout and metrics code.
SIGNAL_NAMES = {
    "output": "psi",
    "reference": "reference",
    "error": "error",
    "control": "bias",
    "saturated": "bias_saturated",
}
#: Units of the signal roles, for reports (the signals themselves are SI/radians).
SIGNAL_UNITS = {"output": "rad", "control": "rad"}
#: The episode figure, in the panel order of the thesis's figures (ch. 4-6).
FIGURE_LAYOUT = FigureLayout(
    panels=(
        FigurePanel(
            "(a) yaw angle ψ (solid), reference (staircase)", "deg", ("psi",), 1 / DEG, ("reference",), ("x", 2)
        ),
        FigurePanel("(b) bias angle β", "deg", ("bias",), 1 / DEG, hold=True),
        FigurePanel("(c) yaw rate", "deg/s", ("yaw_rate",), 1 / DEG, intersample=("x", 1)),
        FigurePanel("(d) lateral velocity", "m/s", ("v",), 1.0, intersample=("x", 0)),
        FigurePanel("(e) lateral force", "N", ("force",), 1.0, intersample=("force", None)),
        FigurePanel("(f) moment", "N m", ("moment",), 1.0, intersample=("moment", None)),
    ),
    track=("Y", "X"),
)


# ----------------------------------------------------------------------------- the task's constants
class BAUVYawTask:
    """The constants of a task derived from its settings; also the view that policies read.

    ``baselines.make(name, task)`` works as with a gym env: the task offers what policies read
    from ``env.unwrapped`` (``nominal_model``, ``T``, ``max_bias``, ``control_limit``,
    ``observation_mode``, ``observation_fields``, ``observation_space``, ``action_space``,
    ``spec``, ``signal_names``) and ``unwrapped`` is the task itself. It holds no episode state.
    ``observation_high`` overrides the observation bounds (the vector env's union over rows).
    """

    def __init__(self, config: BAUVYawConfig, observation_high: np.ndarray | None = None) -> None:
        self.config = config
        self.nominal_model = BAUVYawModel(config.nominal_parameters, config.cycles_per_decision)
        self.T = self.nominal_model.T
        self.n_steps = max(1, int(round(config.duration / self.T)))
        self.duration = config.duration
        self.command: Command = config.command
        self.max_bias = config.max_bias
        self.control_limit = self.max_bias  # physical control for action = 1 (generic name)
        self.observation_mode = config.observation
        self.observation_fields = OBSERVATION_FIELDS[config.observation]
        self.signal_names = dict(SIGNAL_NAMES)
        self.signal_units = dict(SIGNAL_UNITS)
        self.figure_layout = FIGURE_LAYOUT
        self.plant_uncertainty = config.plant_uncertainty
        self.plant_factors = dict(config.plant_factors) if config.plant_factors is not None else None
        self.wave = config.wave
        self.error_scale = config.error_scale
        self.bias_weight = config.bias_weight
        self.max_heading_error = config.max_heading_error
        bound = config.max_heading_error / config.error_scale
        #: (max_heading_error / error_scale)^2: the cost of a step at the error bound.
        self.bound_cost = bound * bound
        #: The true plant when it is the same every episode (nominal, fixed factors and/or wave).
        self.fixed_true_model = self.true_model_for(self.plant_factors)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        high = observation_high if observation_high is not None else self.observation_high(self.command)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        #: The sensor stage (noise, bias, delay of the measured fields, :data:`SENSOR_FIELDS`); its
        #: uniforms follow the plant's and the command's in an episode's draws.
        self.sensor: SensorSpec = sensor_spec(
            SENSOR_FIELDS[config.observation], config.sensor_noise or {}, config.sensor_bias or {},
            config.measurement_delay,
        )  # fmt: skip
        self.sensor_draws = self.sensor.draws if self.sensor.active else 0
        #: True if no measurement of a running episode can leave the observation bounds: the
        #: sensor's largest error (bias bound + largest noise) is inside every measured field's
        #: room between the bounds and the running envelope (float32 rounding of the bounds
        #: included). Then only a terminating step, whose observation is clipped anyway, needs the
        #: bounds check.
        self.sensor_inside_bounds = all(
            e < float(h) * (1.0 - 2.0**-20) - limit
            for e, h, limit in zip(self.sensor.max_error(), high, self._running_envelope(high), strict=False)
        )
        #: The largest change of the applied bias per decision interval [rad] (None: no limit).
        self.bias_step_limit = config.bias_rate_limit

    def _running_envelope(self, high: np.ndarray) -> list[float]:
        """The largest ``|value|`` of each measured field in a running (not terminated) episode:
        ``|v|``, ``|r|`` within the validity envelope, ``|psi| <= |psi_ref| + max_heading_error``
        (``high``'s last entry bounds ``psi_ref``, the command)."""
        limits = {"v": MAX_SWAY_SPEED, "r": MAX_YAW_RATE, "psi": float(high[-1]) + self.max_heading_error}
        return [limits[f] for f in self.sensor.fields]

    def observation_high(self, command: Command) -> np.ndarray:
        """Observation bounds for ``command``: the command's largest ``|r(kT)|`` for ``psi_cmd`` and
        ``psi_ref``, that plus the error bound and pi for ``psi``, twice the envelope for ``v`` and
        ``r``. Inside the envelope every observation is well inside them; the margins are for the
        terminating step, which ends outside (about 1.3x the envelope at most with the default
        decision interval, any plant uncertainty); a terminal observation beyond them (long
        decision intervals of an unstable plant) is clipped to the bounds (:func:`clip_observation`)."""
        if isinstance(command, RandomCommand):
            command_bound = command.max_abs(self.duration)
        else:
            command_bound = float(np.max(np.abs(command.sequence(self.n_steps, self.T))))
        command_bound = max(command_bound, 1e-3)
        bounds = {
            "v": MAX_SWAY_SPEED + OBSERVATION_MARGIN["v"],
            "r": MAX_YAW_RATE + OBSERVATION_MARGIN["r"],
            "psi": command_bound + self.max_heading_error + OBSERVATION_MARGIN["psi"],
            "psi_cmd": command_bound,
            "psi_ref": command_bound,
        }
        return np.array([bounds[f] for f in self.observation_fields], dtype=np.float32)

    @property
    def spec(self) -> EnvSpec:
        """The registered spec of ``BAUVYaw-v0`` (policies read its id)."""
        return registered_spec(ENV_ID)

    @property
    def unwrapped(self) -> BAUVYawTask:
        return self

    def true_model_for(self, plant_factors: Mapping[str, float] | None) -> BAUVYawModel:
        """The true plant with the (validated) factors ``{name: factor}`` and the task's wave; the
        nominal model itself without factors and wave."""
        if not plant_factors and self.wave is None:
            return self.nominal_model
        params = self.nominal_model.params
        if plant_factors:
            params = perturb_parameters(params, plant_factors)
        return BAUVYawModel(params, self.nominal_model.cycles_per_decision, self.wave)

    def true_model_from_factors(self, factors: np.ndarray) -> BAUVYawModel:
        """The true plant of a drawn factor row ``factors`` (columns :data:`PLANT_FACTOR_NAMES`)."""
        return self.true_model_for(dict(zip(PLANT_FACTOR_NAMES, factors.tolist(), strict=True)))

    def __repr__(self) -> str:
        return f"BAUVYawTask({self.config!r})"


# ----------------------------------------------------------------------------- episode draws
def episode_draw_count(command: Command, plant_uncertainty: float) -> int:
    """Uniform draws one reset takes from the row's stream: the plant factors (if ``p > 0``),
    then a random command's :attr:`~auv_envs.references.RandomCommand.N_UNIFORMS`."""
    plant = len(PLANT_FACTOR_NAMES) if plant_uncertainty > 0.0 else 0
    return plant + (RandomCommand.N_UNIFORMS if isinstance(command, RandomCommand) else 0)


def split_draws(u: np.ndarray, task: BAUVYawTask, command: Command) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(true-plant factors or None, command uniforms or None)`` from the uniforms ``u`` of
    :func:`episode_draw_count` (shape ``(m, count)``: one row per episode), in that order."""
    factors = None
    if task.plant_uncertainty > 0.0:
        factors = factor_array_from_uniforms(task.plant_uncertainty, u[:, : len(PLANT_FACTOR_NAMES)])
    command_u = u[:, -RandomCommand.N_UNIFORMS :] if isinstance(command, RandomCommand) else None
    return factors, command_u


# ----------------------------------------------------------------------------- plant maps
# Rows of the state matrix z (one column per row): the observation is a slice of it.
# (beta, 1, v, r, psi) are contiguous (what the sampled-data maps act on: the product reads a view),
# and so are (v, r, psi, r_k, y_m_k) (the observation).
ERR, BETA, ONE, V, R, PSI, CMD, REF = range(8)
MAP_INPUTS = [V, R, PSI, BETA, ONE]  # the written-out map's order: Ad x + Bd beta + du
INPUT_ROWS = slice(BETA, PSI + 1)
OBSERVATION_ROWS = {"state": slice(V, REF + 1), "output": slice(PSI, REF + 1)}


@dataclass(frozen=True)
class PlantMaps:
    """The exact sampled-data maps of ``m`` true plants, plant-last (the layout the rows install).

    ``columns`` (N, 3, 5 + 2K, m): at the N position nodes ``kT + jT/N`` (j = 1..N, the last is
    the next sample), per state row (v, r, psi), the maps (4.6) on ``(v, r, psi, beta, 1)`` and on
    the wave oscillators ``(sin, cos)`` of the K wave harmonics (K = 1, zeros, without a wave):
    :attr:`~auv_envs.models.bauv_batched.BatchedNodeMaps.columns`. ``load_slope`` and
    ``load_offset`` (3, m): ``info``'s ``(bias_deg, force, moment) = slope * beta + offset`` (the
    cycle means of the net fin force and moment (2.5)). ``factors`` (m, 12) or None (fixed plant).
    """

    columns: np.ndarray
    load_slope: np.ndarray
    load_offset: np.ndarray
    factors: np.ndarray | None = None
    fallbacks: int = 0


def _load_coefficients(params: BAUVParameters, factors: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(slope, offset) (3, m): bias in degrees, cycle-mean net fin force and moment (phi_0 = 1 terms of (2.5))."""
    f_a, f_b, m_a, m_b = (np.array([getattr(params, k)[0]]) for k in FIN_VECTORS)
    if factors is not None:  # perturb_parameters' factor * nominal, on the phi_0 terms only
        f_a, f_b, m_a, m_b = (factors[:, PLANT_FACTOR_NAMES.index(k)] * getattr(params, k)[0] for k in FIN_VECTORS)
    F0, M0 = net_fin_load(f_a, m_a, params.fin_offset, params.n_fins)
    F1, M1 = net_fin_load(f_b, m_b, params.fin_offset, params.n_fins)
    slope = np.array(np.broadcast_arrays(1.0 / DEG, F1, M1))
    offset = np.array(np.broadcast_arrays(0.0, F0, M0))
    return slope, offset


def model_plant_maps(model: BAUVYawModel) -> PlantMaps:
    """One plant's maps (its own matrix exponential, :meth:`BAUVYawModel.sampled_data`), m = 1."""
    sd = model.sampled_data()
    nodes = [*sd.node_maps, (sd.Ad, sd.Bd, sd.du, sd.Ew)]
    columns = np.array([np.concatenate((Ad, Bd[:, None], du[:, None], Ew), axis=1) for Ad, Bd, du, Ew in nodes])
    return PlantMaps(columns[..., None], *_load_coefficients(model.params, None))


def drawn_plant_maps(task: BAUVYawTask, factors: np.ndarray) -> PlantMaps:
    """The maps of ``m`` true plants drawn with factor rows ``factors`` (m, 12), in one batched build
    (:func:`~auv_envs.models.bauv_batched.batched_node_maps`: exact, without a 23x23 ``expm`` per plant)."""
    nominal = task.nominal_model
    maps = batched_node_maps(nominal.params, factors, nominal.cycles_per_decision, task.wave)
    return PlantMaps(maps.columns, *_load_coefficients(nominal.params, factors), factors, len(maps.fallback_rows))


def clip_observation(obs: np.ndarray, high: np.ndarray) -> np.ndarray:
    """A terminal observation inside ``Box(-high, high)``: NaN (a non-finite termination) as 0,
    values beyond the bounds at the bounds. Only terminating steps can leave the bounds.

    The result of ``np.clip(np.nan_to_num(obs, nan=0.0), -high, high)`` in a few passes instead of
    nan_to_num's six (the bounds take +-inf to themselves; NaN passes them and is then set to 0).
    ``np.maximum`` then ``np.minimum`` give ``np.clip``'s values (it is defined as that) in a third
    of its time on the vector env's ``(n, 5)`` float32 observations."""
    out = np.maximum(obs, -high)
    np.minimum(out, high, out=out)
    np.copyto(out, 0.0, where=np.isnan(out))
    return out


# ----------------------------------------------------------------------------- actuator, outcome, info
def applied_action(a: Any, max_bias: float) -> tuple[Any, Any, Any]:
    """``(a clipped to [-1, 1], beta = a max_bias, saturated)`` for a float or an array of rows.

    Finite actions outside [-1, 1] are clipped (the actuator limit). "Saturated" means the bias
    sits at the limit (float32 rounding of +-1 included), not that it was clipped here: policies
    clip to the action space themselves.
    """
    if isinstance(a, np.ndarray):
        np.maximum(a, -1.0, out=a)
        np.minimum(a, 1.0, out=a)
    elif a > 1.0 or a < -1.0:
        a = 1.0 if a > 1.0 else -1.0
    return a, a * max_bias, abs(a) >= SATURATION_THRESHOLD


def limit_bias(task: BAUVYawTask, command: Any, previous: Any) -> tuple[Any, Any]:
    """``(applied bias, rate-limited flag)``: the commanded bias moved from the previous interval's
    by at most ``bias_rate_limit`` [rad] (floats or arrays; only called with the limit on)."""
    limit = task.bias_step_limit
    change = command - previous
    limited = (change > limit) | (change < -limit)
    if isinstance(change, float):
        change = limit if change > limit else (-limit if change < -limit else change)
    else:
        change = np.minimum(np.maximum(change, -limit), limit)
    return previous + change, limited


def step_outcome(error: Any, action: Any, v: Any, yaw_rate: Any, steps_done: Any, task: BAUVYawTask) -> tuple[Any, Any]:
    """``(reward, terminated)`` of a step, for floats or arrays of rows.

    ``error = psi[(k+1)T] - y_m[(k+1)T]``, ``v``/``yaw_rate`` the new state, ``steps_done = k+1``.
    Reward ``-[(e / error_scale)^2 + bias_weight a^2]``. Terminated: ``|e| > max_heading_error``,
    or the state leaves the validity envelope (``|v| > 5 m/s``, ``|r| > 5 rad/s``), or is not
    finite (NaN fails every ``<=``). A terminating step is charged the bound's cost
    ``(max_heading_error / error_scale)^2`` for each remaining step, so ending early never pays;
    a non-finite step itself costs the bound too.
    """
    q = error / task.error_scale
    reward = -(q * q + task.bias_weight * action * action)
    inside = (abs(error) <= task.max_heading_error) & (abs(v) <= MAX_SWAY_SPEED) & (abs(yaw_rate) <= MAX_YAW_RATE)
    if isinstance(inside, np.ndarray):
        terminated = np.logical_not(inside, out=inside)
        ended = terminated.nonzero()[0]
        if len(ended):  # the same rule on the ended rows
            finite = np.isfinite(error[ended]) & np.isfinite(v[ended]) & np.isfinite(yaw_rate[ended])
            end = np.where(finite, reward[ended], -task.bound_cost)
            reward[ended] = end - task.bound_cost * (task.n_steps - steps_done[ended])
        return reward, terminated
    if inside:
        return reward, False
    finite = math.isfinite(error) and math.isfinite(v) and math.isfinite(yaw_rate)
    return (reward if finite else -task.bound_cost) - task.bound_cost * (task.n_steps - steps_done), True


def step_info(
    time: Any,
    x: tuple[Any, Any, Any],
    reference: Any,
    command: Any,
    beta: Any,
    saturated: Any,
    loads: Any,
    XY: Any,
    bias_command: Any = None,
    rate_limited: Any = None,
) -> dict[str, Any]:
    """The ``info`` dict from the state after a step or reset (floats for one row, arrays for many).

    ``x = (v, r, psi)``, ``loads = (bias_deg, force, moment)`` (:meth:`BAUVYawRows.loads`),
    ``XY = (X, Y)`` or None (no position tracked: no ``X``, ``Y`` keys). The state is the true one,
    whatever the sensor stage makes of it. With ``bias_rate_limit``, ``bias`` is the applied bias,
    ``bias_command`` the commanded one and ``bias_rate_limited`` the limit's flag.
    """
    v, yaw_rate, psi = x
    bias_deg, force, moment = loads
    info = {
        "time": time,
        "psi": psi,
        "reference": reference,
        "command": command,
        "error": psi - reference,
        "bias": beta,
        "bias_deg": bias_deg,
        "bias_saturated": saturated,
        "force": force,
        "moment": moment,
        "v": v,
        "yaw_rate": yaw_rate,
    }
    if XY is not None:
        info["X"], info["Y"] = XY
    if bias_command is not None:
        info["bias_command"] = bias_command
        info["bias_rate_limited"] = rate_limited
    return info
