"""The settings of ``DivePlane-v0``: :class:`DivePlaneConfig` (every env keyword, checked once) and its limits.

The task kernel (:mod:`auv_envs.tasks.dive_plane`) derives its constants from this record; the
single env, the vector env, the scenarios and ``train.py`` all read it. Units: SI and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from auv_envs.models.remus import HYDRODYNAMIC_COEFFICIENTS, PARAMETER_SETS, RemusParameters
from auv_envs.references import make_command
from auv_envs.settings import EnvSettings, SettingError, check_choice, check_real
from auv_envs.tasks.sensors import check_field_map, sensor_spec
from auv_envs.units import DEG

ENV_ID = "DivePlane-v0"
#: Depth commands and ``max_depth_error`` are limited to +-1000 m, so |z| < 2e3 m while running.
MAX_DEPTH_COMMAND = 1000.0
MAX_SPEED = 20.0
#: Largest episode length in steps (``round(duration / dt)``) and RK4 substeps per step: a day at
#: 0.1 s, or 1000 substeps of a 10 s interval; beyond that a run only exhausts memory or time.
MAX_EPISODE_STEPS = 1_000_000
MAX_SUBSTEPS = 1000
#: Steps of an episode at the default settings (60 s / 0.05 s): the registration's ``max_episode_steps``.
DEFAULT_MAX_EPISODE_STEPS = 1200
#: |action| at or above this counts as "fin at its stop" (float32 rounding of +-1 included).
SATURATION_THRESHOLD = 1.0 - 1e-6
# Finite observation bounds (the env checkers warn about infinite ones). |theta| <= max_pitch <=
# pi/2 and |z| < 2e3 m while running; w and q stay far below 20 (the quadratic drag limits them,
# e.g. |q| < 1 rad/s at 90 deg of fin). Values outside (only at a non-finite or runaway
# termination) are clipped into the box.
OBSERVATION_HIGH = np.array([20.0, 20.0, 1e4, np.pi, 1e4, MAX_SPEED], dtype=np.float32)
PERTURBATION_KEYS = ("plant_perturbation", "plant_factors", "plant_uncertainty")
#: The measured fields (in the state's order) and the largest noise / bias per field (SI units).
SENSOR_FIELDS = ("w", "q", "z", "theta")
SENSOR_BOUNDS = {"w": 5.0, "q": 5.0, "z": 100.0, "theta": 1.0}
#: Largest stern-plane rate limit [rad/s] and servo time constant [s]; largest current [m/s].
MAX_FIN_RATE = 100.0
MAX_TIME_CONSTANT = 100.0
MAX_CURRENT = 5.0
#: Largest time constant of the slowly varying current [s].
MAX_CURRENT_TIME_CONSTANT = 1e4


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class DivePlaneConfig(EnvSettings):
    """The settings of ``DivePlane-v0`` (the env keywords, documented in ``DivePlaneEnv``), checked once.

    Numbers are stored as floats, ``speed`` as a float or a ``(low, high)`` pair, ``depth`` as a
    float, ``"random"`` or a command object (a dict is built with ``make_command``),
    ``initial_state`` as four floats and ``plant_factors`` as a dict of floats.
    """

    ENV_ID = ENV_ID

    depth: Any = "random"
    depth_range: float = 3.0
    speed: float | tuple[float, float] = 2.0
    duration: float = 60.0
    dt: float = 0.05
    integration_step: float = 0.02
    max_fin_angle: float = 20.0 * DEG
    parameter_set: str = "prestero2001"
    neutrally_buoyant: bool = False
    plant_perturbation: float | None = None
    plant_factors: dict[str, float] | None = None
    plant_uncertainty: float = 0.0
    initial_state: tuple[float, float, float, float] | None = None
    depth_error_scale: float = 1.0
    fin_weight: float = 0.1
    max_pitch: float = 60.0 * DEG
    max_depth_error: float = 10.0
    parameters: RemusParameters | None = None
    sensor_noise: dict[str, float] | None = None
    sensor_bias: dict[str, float] | None = None
    measurement_delay: int = 0
    fin_rate_limit: float | None = None
    fin_time_constant: float = 0.0
    current: tuple[float, float] | None = None
    current_variation: tuple[float, float] | None = None
    current_time_constant: float = 60.0

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(
            self,
            "depth_range",
            check_real("depth_range", self.depth_range, 0.0, MAX_DEPTH_COMMAND, low_open=True, unit="m"),
        )
        put(self, "speed", _speed(self.speed))
        put(self, "dt", check_real("dt", self.dt, 1e-4, 10.0, unit="s"))
        put(self, "integration_step", check_real("integration_step", self.integration_step, 1e-4, 1.0, unit="s"))
        substeps = _substeps(self.dt, self.integration_step)
        if substeps > MAX_SUBSTEPS:
            raise SettingError(
                f"integration_step must give at most {MAX_SUBSTEPS} RK4 substeps per control interval dt = {self.dt} s "
                f"(integration_step >= {self.dt / MAX_SUBSTEPS:g} s), got {self.integration_step!r} "
                f"({substeps} substeps)"
            )
        put(self, "duration", check_real("duration", self.duration, self.dt, MAX_EPISODE_STEPS * self.dt, unit="s"))
        put(
            self,
            "max_fin_angle",
            check_real("max_fin_angle", self.max_fin_angle, 0.0, math.pi / 2, low_open=True, unit="rad"),
        )
        check_choice("parameter_set", self.parameter_set, PARAMETER_SETS)
        if not isinstance(self.neutrally_buoyant, bool | np.bool_):
            raise SettingError(f"neutrally_buoyant must be a bool, got {self.neutrally_buoyant!r}")
        put(self, "neutrally_buoyant", bool(self.neutrally_buoyant))
        if self.plant_perturbation is not None:
            put(
                self,
                "plant_perturbation",
                check_real("plant_perturbation", self.plant_perturbation, -1.0, 1.0, low_open=True, high_open=True),
            )
        if self.plant_factors is not None:
            put(self, "plant_factors", _plant_factors(self.plant_factors))
        put(
            self, "plant_uncertainty", check_real("plant_uncertainty", self.plant_uncertainty, 0.0, 1.0, high_open=True)
        )
        given = [k for k in PERTURBATION_KEYS[:2] if getattr(self, k) is not None]
        given += ["plant_uncertainty"] if self.plant_uncertainty > 0.0 else []
        if len(given) > 1:
            raise SettingError(f"give at most one of plant_perturbation, plant_factors, plant_uncertainty; got {given}")
        put(self, "depth_error_scale", check_real("depth_error_scale", self.depth_error_scale, 1e-3, 1e3, unit="m"))
        put(self, "fin_weight", check_real("fin_weight", self.fin_weight, 0.0, 1e3))
        put(self, "max_pitch", check_real("max_pitch", self.max_pitch, 0.0, math.pi / 2, low_open=True, unit="rad"))
        put(
            self,
            "max_depth_error",
            check_real("max_depth_error", self.max_depth_error, 0.0, MAX_DEPTH_COMMAND, low_open=True, unit="m"),
        )
        put(self, "initial_state", _initial_state(self.initial_state, self.max_pitch))
        put(self, "depth", _depth_command(self.depth))
        if self.parameters is not None and not isinstance(self.parameters, RemusParameters):
            raise SettingError(f"parameters must be RemusParameters or None, got {type(self.parameters).__name__}")
        noise = check_field_map("sensor_noise", self.sensor_noise, SENSOR_FIELDS, SENSOR_BOUNDS)
        bias = check_field_map("sensor_bias", self.sensor_bias, SENSOR_FIELDS, SENSOR_BOUNDS)
        put(self, "sensor_noise", noise or None)
        put(self, "sensor_bias", bias or None)
        put(self, "measurement_delay", sensor_spec(SENSOR_FIELDS, noise, bias, self.measurement_delay).delay)
        if self.fin_rate_limit is not None:
            put(
                self,
                "fin_rate_limit",
                check_real("fin_rate_limit", self.fin_rate_limit, 0.0, MAX_FIN_RATE, low_open=True, unit="rad/s"),
            )
        put(
            self,
            "fin_time_constant",
            check_real("fin_time_constant", self.fin_time_constant, 0.0, MAX_TIME_CONSTANT, unit="s"),
        )
        put(self, "current", _current(self.current))
        put(self, "current_variation", _current(self.current_variation, "current_variation", signed=False))
        put(
            self,
            "current_time_constant",
            check_real(
                "current_time_constant",
                self.current_time_constant,
                0.0,
                MAX_CURRENT_TIME_CONSTANT,
                low_open=True,
                unit="s",
            ),
        )

    @classmethod
    def from_scenario(cls, name: str, **overrides: Any) -> DivePlaneConfig:
        """The settings of scenario ``name`` with ``overrides``; a perturbation keyword among the
        overrides replaces the scenario's perturbation (at most one may be given)."""
        from auv_envs.scenarios import get_scenario  # scenarios import references only

        kwargs = dict(get_scenario(name, env_id=ENV_ID).env_kwargs)
        if any(k in overrides for k in PERTURBATION_KEYS):
            for k in PERTURBATION_KEYS:
                kwargs.pop(k, None)
        return cls.from_kwargs(**{**kwargs, **overrides})

    @property
    def speed_range(self) -> tuple[float, float]:
        """``(low, high)`` of the per-episode speed [m/s] (equal for a fixed speed)."""
        return self.speed if isinstance(self.speed, tuple) else (self.speed, self.speed)

    @property
    def substeps(self) -> int:
        """RK4 substeps per control interval: ``ceil(dt / integration_step)``."""
        return _substeps(self.dt, self.integration_step)

    @property
    def n_steps(self) -> int:
        """Steps per episode: ``round(duration / dt)`` (at least 1)."""
        return max(1, int(round(self.duration / self.dt)))


def _current(current: Any, name: str = "current", signed: bool = True) -> tuple[float, float] | None:
    """A (horizontal, vertical) pair [m/s] (``signed=False``: standard deviations, >= 0); None for (0, 0)."""
    if current is None:
        return None
    what = "earth-frame water velocity" if signed else "standard deviations of the earth-frame water velocity"
    if isinstance(current, str | bytes | dict) or np.shape(current) != (2,):
        raise SettingError(f"{name} must be None or (horizontal, vertical) {what} [m/s], got {current!r}")
    low = -MAX_CURRENT if signed else 0.0
    uc, wc = (
        check_real(f"{name} {n}", v, low, MAX_CURRENT, unit="m/s")
        for n, v in zip(("horizontal", "vertical"), current, strict=True)
    )
    return None if uc == 0.0 and wc == 0.0 else (uc, wc)


def _substeps(dt: float, integration_step: float) -> int:
    return max(1, math.ceil(dt / integration_step - 1e-9))


def _speed(speed: Any) -> float | tuple[float, float]:
    if isinstance(speed, tuple | list | np.ndarray) and np.ndim(speed) == 1:
        if len(speed) != 2:
            raise SettingError(f"speed must be a number [m/s] or a (low, high) pair, got {speed!r}")
        lo = check_real("speed low", speed[0], 0.0, MAX_SPEED, low_open=True, unit="m/s")
        hi = check_real("speed high", speed[1], lo, MAX_SPEED, unit="m/s")
        return (lo, hi) if hi > lo else lo
    return check_real("speed", speed, 0.0, MAX_SPEED, low_open=True, unit="m/s")


def _plant_factors(factors: Any) -> dict[str, float]:
    if not isinstance(factors, dict):
        raise SettingError(f"plant_factors must be a dict {{coefficient: p_a/p*}}, got {factors!r}")
    bad = sorted(set(factors) - set(HYDRODYNAMIC_COEFFICIENTS), key=str)
    if bad:
        raise SettingError(f"plant_factors: unknown plant factor(s) {bad}; valid: {list(HYDRODYNAMIC_COEFFICIENTS)}")
    return {k: check_real(f"plant_factors[{k!r}]", v, 0.0, 10.0, low_open=True) for k, v in factors.items()}


def _initial_state(x0: Any, max_pitch: float) -> tuple[float, float, float, float]:
    if x0 is None:
        return (0.0, 0.0, 0.0, 0.0)
    if isinstance(x0, str | bytes | dict) or len(np.shape(x0)) != 1 or np.shape(x0)[0] != 4:
        raise SettingError(f"initial_state must be 4 finite numbers (w, q, z, theta), got {x0!r}")
    w, q, z, th = x0
    return (
        check_real(
            "initial_state w", w, -OBSERVATION_HIGH[0], OBSERVATION_HIGH[0], low_open=True, high_open=True, unit="m/s"
        ),
        check_real(
            "initial_state q", q, -OBSERVATION_HIGH[1], OBSERVATION_HIGH[1], low_open=True, high_open=True, unit="rad/s"
        ),
        check_real("initial_state z", z, -MAX_DEPTH_COMMAND, MAX_DEPTH_COMMAND, unit="m"),
        check_real("initial_state theta", th, -max_pitch, max_pitch, unit="rad (|theta| <= max_pitch)"),
    )


def _depth_command(depth: Any) -> Any:
    if isinstance(depth, str):
        if depth != "random":
            raise SettingError(f"depth must be a number [m], 'random', a command or a dict; got {depth!r}")
        return depth
    if isinstance(depth, dict):
        try:
            return make_command(depth)
        except (TypeError, ValueError) as err:  # the message names the keyword, then what was wrong
            raise SettingError(f"depth: {err}") from None
    if callable(getattr(depth, "sequence", None)):
        return depth
    return check_real("depth", depth, -MAX_DEPTH_COMMAND, MAX_DEPTH_COMMAND, unit="m")


def make_config(scenario: str | None = None, config: DivePlaneConfig | None = None, **keywords: Any) -> DivePlaneConfig:
    """The settings of an env built with these keywords: ``config`` itself, or the scenario's
    settings (if given) with the keywords on top. A keyword given as None counts as not given."""
    given = {k: v for k, v in keywords.items() if v is not None}
    if config is not None:
        if scenario is not None or given:
            raise TypeError(f"{ENV_ID}: give config=... alone, not with scenario or keywords {sorted(given)}")
        if not isinstance(config, DivePlaneConfig):
            raise TypeError(f"config must be a DivePlaneConfig, got {type(config).__name__}")
        return config
    if scenario is not None:
        return DivePlaneConfig.from_scenario(scenario, **given)
    return DivePlaneConfig.from_kwargs(**given)
