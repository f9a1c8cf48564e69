"""The settings of ``BAUVYaw-v0``: :class:`BAUVYawConfig` (every env keyword, checked once) and its limits.

The task kernel (:mod:`auv_envs.tasks.bauv_yaw`) derives its constants from this record; the
single env, the vector env, the scenarios and ``train.py`` all read it. Units: SI and radians.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from auv_envs.models.bauv import (
    PLANT_FACTOR_NAMES,
    BAUVParameters,
    WaveDisturbance,
)
from auv_envs.references import make_command
from auv_envs.settings import EnvSettings, SettingError, check_choice, check_int, check_real
from auv_envs.tasks.sensors import check_field_map, sensor_spec
from auv_envs.units import DEG

ENV_ID = "BAUVYaw-v0"
OBSERVATION_FIELDS = {
    "state": ("v", "r", "psi", "psi_cmd", "psi_ref"),
    "output": ("psi", "psi_cmd", "psi_ref"),
}
# Validity envelope of the linearized model (U = 0.7 m/s): leaving it terminates the episode.
#: Longest episode in decision steps (``duration / T``): memory and time per episode stay bounded.
MAX_STEPS = 1_000_000
_WAVE_FIELDS = tuple(f.name for f in dataclasses.fields(WaveDisturbance))
#: Most harmonics in a ``wave`` sequence (each adds a (sin, cos) pair per step and two states
#: to the augmented matrix exponential of the exact model).
MAX_WAVE_COMPONENTS = 100
#: The measured fields per observation mode (in the state's order, the observation's head), and
#: the largest noise std / bias per field (SI units; small against the observation bounds' margins).
SENSOR_FIELDS = {"state": ("v", "r", "psi"), "output": ("psi",)}
SENSOR_BOUNDS = {"v": 0.5, "r": 0.5, "psi": 0.2}


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class BAUVYawConfig(EnvSettings):
    """Settings of ``BAUVYaw-v0`` (the keywords of ``gym.make``, see the env's docstring), validated once.

    Every field is checked for type, finiteness and a sane range, with a message naming the
    field, what was expected and what was given (:class:`~auv_envs.settings.SettingError`, a
    ``ValueError``). Ranges: ``duration`` in ``[T, MAX_STEPS T]`` s; ``fin_offset`` in
    ``[-1, 1]`` m; ``n_fins`` in ``[1, 8]``; ``fin_frequency`` in ``(0, 100]`` Hz;
    ``cycles_per_decision`` in ``[1, 100]``; ``max_bias`` in ``(0, pi/2]`` rad;
    ``plant_uncertainty`` in ``[0, 1)``; ``plant_factors`` values in ``(0, 10]``;
    ``error_scale`` in ``[1e-3, 100]`` rad; ``bias_weight`` in ``[0, 1e6]``;
    ``max_heading_error`` in ``(0, 100]`` rad (so every reward is finite); wave amplitudes
    within ``1e4`` N (N m), frequency in ``(0, 1000]`` Hz, phases within ``100`` rad; a ``wave``
    sequence (their sum) has 1 to ``MAX_WAVE_COMPONENTS`` entries (an empty one is refused: no
    wave is ``None``). ``command`` is normalized to a command object, ``wave`` to a
    :class:`WaveDisturbance` or a tuple of them, ``plant_factors`` to a dict of floats.
    """

    ENV_ID: ClassVar[str] = ENV_ID

    observation: str = "state"
    command: Any = "random"
    duration: float = 60.0
    fin_offset: float | None = None  # None: the parameters' value (0.01 m)
    n_fins: int = 1
    fin_frequency: float | None = None  # None: the parameters' value (8 Hz)
    cycles_per_decision: int = 1
    max_bias: float = 60.0 * DEG
    plant_uncertainty: float = 0.0
    plant_factors: Mapping[str, float] | None = None
    wave: WaveDisturbance | Mapping[str, float] | Sequence[WaveDisturbance | Mapping[str, float]] | None = None
    error_scale: float = 10.0 * DEG
    bias_weight: float = 0.1
    max_heading_error: float = 90.0 * DEG
    parameters: BAUVParameters | None = None
    sensor_noise: Mapping[str, float] | None = None
    sensor_bias: Mapping[str, float] | None = None
    measurement_delay: int = 0
    bias_rate_limit: float | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        check_choice("observation", self.observation, tuple(OBSERVATION_FIELDS))
        put(self, "command", make_command(self.command))
        if self.parameters is not None and not isinstance(self.parameters, BAUVParameters):
            raise SettingError(f"parameters must be a BAUVParameters or None, got {type(self.parameters).__name__}")
        if self.fin_offset is not None:
            put(self, "fin_offset", check_real("fin_offset", self.fin_offset, -1.0, 1.0, unit="m"))
        put(self, "n_fins", check_int("n_fins", self.n_fins, 1, 8))
        if self.fin_frequency is not None:
            put(self, "fin_frequency", check_real("fin_frequency", self.fin_frequency, 0.0, 100.0, low_open=True))
        put(self, "cycles_per_decision", check_int("cycles_per_decision", self.cycles_per_decision, 1, 100))
        frequency = self.fin_frequency or (self.parameters or BAUVParameters()).fin_frequency
        T = self.cycles_per_decision / frequency
        unit = f"s; the decision interval T = cycles_per_decision / fin_frequency = {T:g} s"
        put(self, "duration", check_real("duration", self.duration, T, MAX_STEPS * T, unit=unit))
        put(self, "max_bias", check_real("max_bias", self.max_bias, 0.0, math.pi / 2, low_open=True, unit="rad"))
        p = check_real("plant_uncertainty", self.plant_uncertainty, 0.0, 1.0, high_open=True)
        put(self, "plant_uncertainty", p)
        if self.plant_factors is not None:
            if not isinstance(self.plant_factors, Mapping):
                raise SettingError(
                    f"plant_factors must be a dict {{name: factor}} or None, got {type(self.plant_factors).__name__}"
                )
            unknown = sorted(set(self.plant_factors) - set(PLANT_FACTOR_NAMES), key=str)
            if unknown:
                valid = list(PLANT_FACTOR_NAMES)
                raise SettingError(f"plant_factors: unknown plant factor(s) {unknown}; valid: {valid}")
            if p > 0.0:
                raise SettingError("give plant_factors or plant_uncertainty, not both")
            factors = {
                name: check_real(f"plant_factors[{name!r}]", value, 0.0, 10.0, low_open=True)
                for name, value in self.plant_factors.items()
            }
            put(self, "plant_factors", factors)
        put(self, "wave", _wave(self.wave))
        put(self, "error_scale", check_real("error_scale", self.error_scale, 1e-3, 100.0, unit="rad"))
        put(self, "bias_weight", check_real("bias_weight", self.bias_weight, 0.0, 1e6))
        bound = check_real("max_heading_error", self.max_heading_error, 0.0, 100.0, low_open=True, unit="rad")
        put(self, "max_heading_error", bound)
        fields = SENSOR_FIELDS[self.observation]
        noise = check_field_map("sensor_noise", self.sensor_noise, fields, SENSOR_BOUNDS)
        bias = check_field_map("sensor_bias", self.sensor_bias, fields, SENSOR_BOUNDS)
        put(self, "sensor_noise", noise or None)
        put(self, "sensor_bias", bias or None)
        put(self, "measurement_delay", sensor_spec(fields, noise, bias, self.measurement_delay).delay)
        if self.bias_rate_limit is not None:
            limit = check_real(
                "bias_rate_limit", self.bias_rate_limit, 0.0, math.pi, low_open=True, unit="rad per step"
            )
            put(self, "bias_rate_limit", limit)

    @property
    def nominal_parameters(self) -> BAUVParameters:
        """The nominal plant's parameters: ``parameters`` with ``n_fins``, ``fin_offset``, ``fin_frequency``."""
        changes: dict[str, Any] = {"n_fins": self.n_fins}
        if self.fin_offset is not None:
            changes["fin_offset"] = self.fin_offset
        if self.fin_frequency is not None:
            changes["fin_frequency"] = self.fin_frequency
        return (self.parameters or BAUVParameters()).replace(**changes)

    def replace(self, **changes: Any) -> BAUVYawConfig:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_env_keywords(cls, scenario: str | None = None, **kwargs: Any) -> BAUVYawConfig:
        """The settings of ``gym.make("BAUVYaw-v0", scenario=..., **kwargs)``: the scenario's, then
        ``kwargs`` on top; ``command=None`` and ``duration=None`` mean "not given"."""
        given = {k: v for k, v in kwargs.items() if not (v is None and k in ("command", "duration"))}
        return cls.from_scenario(scenario, **given) if scenario is not None else cls.from_kwargs(**given)


def _wave(wave: Any) -> WaveDisturbance | tuple[WaveDisturbance, ...] | None:
    """One harmonic as a WaveDisturbance; a list/tuple (their sum) as a tuple of them."""
    if wave is None or isinstance(wave, WaveDisturbance):
        return wave
    if isinstance(wave, Mapping):
        return _wave_harmonic(wave, "wave")
    if not isinstance(wave, list | tuple):
        raise SettingError(
            "wave must be a WaveDisturbance, a dict of its fields, a list/tuple of those (their sum) "
            f"or None; got {type(wave).__name__}"
        )
    if not 1 <= len(wave) <= MAX_WAVE_COMPONENTS:
        raise SettingError(
            f"wave: a sequence must have 1 to {MAX_WAVE_COMPONENTS} harmonics, got {len(wave)}"
            + (" (no wave is wave=None)" if not wave else "")
        )
    components = []
    for i, component in enumerate(wave):
        if isinstance(component, Mapping):
            component = _wave_harmonic(component, f"wave[{i}]")
        elif not isinstance(component, WaveDisturbance):
            raise SettingError(
                f"wave[{i}] must be a WaveDisturbance or a dict of its fields, got {type(component).__name__}"
            )
        components.append(component)
    return tuple(components)


def _wave_harmonic(wave: Mapping[str, Any], where: str) -> WaveDisturbance:
    unknown = sorted(set(wave) - set(_WAVE_FIELDS), key=str)
    if unknown:
        raise SettingError(f"unknown {where} field(s) {unknown}; valid: {list(_WAVE_FIELDS)}")
    values = {}
    for name, value in wave.items():
        if name == "frequency":
            values[name] = check_real(f"{where}['frequency']", value, 0.0, 1000.0, low_open=True, unit="Hz")
        elif name.endswith("amplitude"):
            values[name] = check_real(f"{where}[{name!r}]", value, -1e4, 1e4)
        else:
            values[name] = check_real(f"{where}[{name!r}]", value, -100.0, 100.0, unit="rad")
    return WaveDisturbance(**values)
