"""Heading reference commands ``r(kT)`` for the BAUV yaw environment (radians, seconds).

The thesis's command generators (sections 4.3, 5.3, 6.4) and a randomized generator for
training. Each command gives the whole sequence ``r(0), r(T), ..., r(nT)`` at once, so the
environment looks it up per step instead of recomputing it. The reference-model output is
``y_m[(k+1)T] = r(kT)`` (W_m(z) = 1/z, (4.8)-(4.9)) with ``y_m(0) = 0``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from auv_envs.trig import sin_from_half_angle

__all__ = [
    "SetPoint",
    "Sinusoid",
    "Turn",
    "RandomCommand",
    "Command",
    "COMMAND_KINDS",
    "CommandTable",
    "REFERENCE_CHUNK",
    "make_command",
]


def _check_finite(obj: object) -> None:
    for name, value in vars(obj).items():  # the dataclass fields (cheaper than fields(): resets call this)
        if isinstance(value, float | int) and not math.isfinite(value):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {value!r}")


@dataclass(frozen=True)
class SetPoint:
    """Exponentially shaped set point ``r(kT) = [1 - exp(-rate * s_k * (k - delay) T)] target``.

    ``s_k = min(ramp_cap, ramp_step * k)`` when ``ramp_step`` is given (the command shaping of
    section 6.4, "tau incremented in steps of 0.01 from 0 to 1"; ``ramp_cap=None`` leaves it
    uncapped), else ``s_k = 1``.
    ``delay`` is in samples (section 4.3 uses ``k - 1``). ``target`` [rad], ``rate`` [1/s].
    """

    target: float
    rate: float
    delay: int = 0
    ramp_step: float | None = None
    ramp_cap: float | None = 1.0

    def __post_init__(self) -> None:
        _check_finite(self)
        if self.rate <= 0:
            raise ValueError(f"SetPoint.rate must be > 0 (1/s), got {self.rate}")
        if self.ramp_step is not None and self.ramp_step <= 0:
            raise ValueError(f"SetPoint.ramp_step must be > 0 or None, got {self.ramp_step}")
        if self.ramp_cap is not None and self.ramp_cap <= 0:
            raise ValueError(f"SetPoint.ramp_cap must be > 0 or None, got {self.ramp_cap}")

    def sequence(self, n_steps: int, T: float) -> np.ndarray:
        """``r(kT)`` for ``k = 0..n_steps``."""
        return self.values(np.arange(n_steps + 1, dtype=float), T)

    def values(self, k: np.ndarray, T: float) -> np.ndarray:
        """``r(kT)`` at the sample indices ``k`` (float array; the fields may be arrays that broadcast)."""
        if self.ramp_step is None:
            s = 1.0
        elif self.ramp_cap is None:
            s = self.ramp_step * k
        else:
            s = np.minimum(self.ramp_cap, self.ramp_step * k)
        return (1.0 - np.exp(-self.rate * s * (k - self.delay) * T)) * self.target


@dataclass(frozen=True)
class Sinusoid:
    """``r(kT) = amplitude [1 - exp(-ramp_rate kT)] sin(angular_frequency kT + phase)``.

    ``ramp_rate=None`` gives the plain sinusoid of section 4.3 (case A2). ``amplitude`` [rad],
    ``angular_frequency`` [rad/s], ``ramp_rate`` [1/s].
    """

    amplitude: float
    angular_frequency: float = 1.0
    ramp_rate: float | None = None
    phase: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)
        if self.angular_frequency <= 0:
            raise ValueError(f"Sinusoid.angular_frequency must be > 0 (rad/s), got {self.angular_frequency}")
        if self.ramp_rate is not None and self.ramp_rate <= 0:
            raise ValueError(f"Sinusoid.ramp_rate must be > 0 or None, got {self.ramp_rate}")

    def sequence(self, n_steps: int, T: float) -> np.ndarray:
        """``r(kT)`` for ``k = 0..n_steps``."""
        return self.values(np.arange(n_steps + 1, dtype=float), T)

    def values(self, k: np.ndarray, T: float) -> np.ndarray:
        """``r(kT)`` at the sample indices ``k`` (float array; the fields may be arrays that broadcast)."""
        t = k * T
        envelope = 1.0 if self.ramp_rate is None else 1.0 - np.exp(-self.ramp_rate * t)
        # sin from tan(x/2) (a few ulp from np.sin, 4x faster: the vector env's chunks are hot).
        return self.amplitude * envelope * sin_from_half_angle(0.5 * (self.angular_frequency * t + self.phase))


@dataclass(frozen=True)
class Turn:
    """Constant-rate turn ``r(kT) = rate kT`` [rad], optionally held at ``final`` [rad]."""

    rate: float
    final: float | None = None

    def __post_init__(self) -> None:
        _check_finite(self)
        if self.rate == 0:
            raise ValueError("Turn.rate must be non-zero (rad/s)")
        if self.final is not None and self.final * self.rate <= 0:
            raise ValueError("Turn.final must have the sign of Turn.rate")

    def sequence(self, n_steps: int, T: float) -> np.ndarray:
        """``r(kT)`` for ``k = 0..n_steps``."""
        return self.values(np.arange(n_steps + 1, dtype=float), T)

    def values(self, k: np.ndarray, T: float) -> np.ndarray:
        """``r(kT)`` at the sample indices ``k`` (float array; the fields may be arrays that broadcast)."""
        r = self.rate * k * T
        if self.final is not None:
            r = np.clip(r, np.minimum(0.0, self.final), np.maximum(0.0, self.final))
        return r


@dataclass(frozen=True)
class RandomCommand:
    """Randomized training commands: one of set point, sinusoid or turn per episode.

    Drawn from the environment's ``np_random`` at every reset (so ``reset(seed=...)``
    reproduces it), always :attr:`N_UNIFORMS` draws of ``rng.random()`` per command. Ranges:
    set-point target uniform in ``+-max_heading`` with rate in ``rate_range``; sinusoid
    amplitude in ``[0.1, 0.5] max_heading``, angular frequency in ``frequency_range``, ramp rate
    in ``rate_range``; turn rate in ``[0.25, 1] max_turn_rate`` with a random sign.
    """

    max_heading: float = math.radians(60.0)
    rate_range: tuple[float, float] = (0.05, 0.5)
    frequency_range: tuple[float, float] = (0.1, 1.0)
    max_turn_rate: float = math.radians(4.0)
    kinds: tuple[str, ...] = ("setpoint", "sinusoid", "turn")

    N_UNIFORMS: ClassVar[int] = 4  # draws of rng.random() per sampled command

    def __post_init__(self) -> None:
        bad = sorted(set(self.kinds) - {"setpoint", "sinusoid", "turn"})
        if bad or not self.kinds:
            raise ValueError(f"RandomCommand.kinds must be a non-empty subset of setpoint, sinusoid, turn; got {bad}")
        if self.max_heading <= 0 or self.max_turn_rate <= 0:
            raise ValueError("RandomCommand.max_heading and max_turn_rate must be > 0")
        for name in ("rate_range", "frequency_range"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi):
                raise ValueError(f"RandomCommand.{name} must satisfy 0 < low <= high, got {(lo, hi)}")

    def max_abs(self, duration: float) -> float:
        """Largest ``|r|`` any sampled command can reach within ``duration`` [s]."""
        bound = self.max_heading if {"setpoint", "sinusoid"} & set(self.kinds) else 0.0
        if "turn" in self.kinds:
            bound = max(bound, self.max_turn_rate * duration)
        return bound

    def sample(self, rng: np.random.Generator) -> SetPoint | Sinusoid | Turn:
        """One command from the next :attr:`N_UNIFORMS` draws of ``rng.random()``."""
        return self.from_uniforms(rng.random(self.N_UNIFORMS))

    def from_uniforms(self, u: Any) -> SetPoint | Sinusoid | Turn:
        """The command that the :attr:`N_UNIFORMS` uniforms ``u`` in [0, 1) select (see :meth:`parameters`)."""
        u0, u1, u2, u3 = (float(v) for v in np.asarray(u, dtype=float).reshape(self.N_UNIFORMS))
        name = self.kinds[int(u0 * len(self.kinds))]
        return COMMAND_KINDS[name](**self._fields(name, u1, u2, u3))

    def parameters(self, u: np.ndarray) -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]]]:
        """Commands of ``m`` episodes from uniforms ``u`` of shape ``(m, N_UNIFORMS)``, batched.

        Returns the kind of each episode (index into :attr:`kinds`) and, for every kind, its
        fields' values for all ``m`` rows (only the rows of that kind are meant). ``u[:, 0]``
        picks the kind, ``u[:, 1:]`` the parameters (unused ones are still consumed, so every
        episode takes the same number of draws: the vector env reads them from per-row streams).
        The values are those of :meth:`from_uniforms`, bit for bit (one formula, :meth:`_fields`).
        """
        kind = (u[:, 0] * len(self.kinds)).astype(np.intp)
        return kind, {name: self._fields(name, u[:, 1], u[:, 2], u[:, 3]) for name in self.kinds}

    def _fields(self, name: str, u1: Any, u2: Any, u3: Any) -> dict[str, Any]:
        """One kind's fields from uniforms (floats or arrays): ``low + (high - low) u`` as ``rng.uniform``."""
        mh = self.max_heading
        r_lo, r_hi = self.rate_range
        if name == "setpoint":
            return {"target": -mh + (mh - -mh) * u1, "rate": r_lo + (r_hi - r_lo) * u2}
        if name == "sinusoid":
            f_lo, f_hi = self.frequency_range
            return {
                "amplitude": (0.1 + (0.5 - 0.1) * u1) * mh,
                "angular_frequency": f_lo + (f_hi - f_lo) * u2,
                "ramp_rate": r_lo + (r_hi - r_lo) * u3,
            }
        sign = 1.0 - 2.0 * (u1 >= 0.5)  # +1 below 0.5, -1 above (floats and arrays alike)
        return {"rate": (0.25 + (1.0 - 0.25) * u2) * self.max_turn_rate * sign}


Command = SetPoint | Sinusoid | Turn | RandomCommand
COMMAND_KINDS: dict[str, type] = {
    "setpoint": SetPoint,
    "sinusoid": Sinusoid,
    "turn": Turn,
    "random": RandomCommand,
}


def make_command(spec: Command | str | dict[str, Any]) -> Command:
    """Build a command from an instance, a kind name (``"random"``) or a dict with ``kind``.

    Example: ``make_command({"kind": "setpoint", "target": 0.1745, "rate": 0.1})``.
    """
    if isinstance(spec, SetPoint | Sinusoid | Turn | RandomCommand):
        return spec
    if isinstance(spec, str):
        spec = {"kind": spec}
    if not isinstance(spec, dict):
        raise TypeError(
            f"command must be a command object, a kind name or a dict with 'kind'; got {type(spec).__name__}"
        )
    params = dict(spec)
    if "kind" not in params:
        kinds = sorted(COMMAND_KINDS)
        raise ValueError(f"a command dict needs a 'kind' (one of {kinds}); got the keys {sorted(map(str, params))}")
    kind = params.pop("kind")
    if not isinstance(kind, str) or kind not in COMMAND_KINDS:
        raise ValueError(f"unknown command kind {kind!r}; valid: {sorted(COMMAND_KINDS)}")
    cls = COMMAND_KINDS[kind]
    valid = [f.name for f in fields(cls)]
    unknown = sorted(map(str, set(params) - set(valid)))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown} for command {kind!r}; valid: {valid}")
    try:
        return cls(**params)
    except TypeError as err:  # missing required parameter
        raise ValueError(f"command {kind!r}: {err}; parameters: {valid}") from None


#: Reference samples r(kT) evaluated per row at a time (at a reset, then every REFERENCE_CHUNK steps).
REFERENCE_CHUNK = 32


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


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))
