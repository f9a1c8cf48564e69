"""The sensor stage of every task, written once: white noise, a per-episode bias and a delay line.

A task names its measured fields (e.g. ``("w", "q", "z", "theta")``); the settings give, per
field, the standard deviation of additive white Gaussian noise (``sensor_noise``), the half-width
of a constant per-episode bias drawn uniform in ``[-b, b]`` (``sensor_bias``), and one integer
delay ``d`` (``measurement_delay``, decision intervals): the observation at step ``k`` holds the
measurement taken at step ``k - d`` (the initial measurement repeated before that). Only the
measured fields pass through the stage; the plant's true state stays the task's.

Randomness comes from the episode's uniform draws, so a reset with a seed reproduces the noisy
episode bit for bit and row ``i`` of a vector env equals the single env with the same seed: one
uniform per biased field (the bias), then one uniform ``u`` that keys the episode's noise (if any
field is noisy). With every field at 0 and ``d = 0`` the stage is off (:attr:`SensorSpec.active`
is False): no draws, no work.

The noise generator (counter-based: a pure function of the episode's key and a counter, so
nothing per row to create at a reset and no stream to keep in step):

* key ``K = fmix64(floor(u 2^53))``, with ``fmix64`` MurmurHash3's 64-bit finalizer;
* at step ``k`` the ``c`` noisy fields take ``P = ceil(c / 2)`` hashes
  ``h_q = fmix64(K + (k P + q) G)``, ``q = 0 .. P-1`` (``G`` the 64-bit golden ratio, wrapping
  arithmetic: the SplitMix64 sequence of the key);
* each hash gives two standard normals by Box-Muller in float32: its high and low 32-bit halves
  ``a``, ``b`` become ``A = 1 + (a >> 9) 2^-23`` and ``B = 1 + (b >> 9) 2^-23`` in [1, 2) (23
  random mantissa bits, set by bit operations), ``rho = sqrt(-2 ln(2 - A))``, ``theta = 2 pi B``;
  noisy field ``2q`` gets ``rho cos(theta)``, field ``2q + 1`` gets ``rho sin(theta)`` (with odd
  ``c`` the last sine is unused). ``2 - A`` is in (0, 1], so ``|z| <= sqrt(46 ln 2) = 5.65``
  (:data:`MAX_ABS_NORMAL`; beyond it once in 6e7 draws of a true normal);
* measurement ``value + bias + float32(std) * z`` (the product in float32, the sums in float64).

The float32 functions (``log``, ``cos``, ``sin``) are NumPy's vectorized loops on contiguous
arrays in every path, whose results do not depend on an element's position; the rest is exact
integer arithmetic or correctly rounded, so every path gets the same numbers.

:class:`FloatSensor` is the stage for one row on Python floats (the single env: a NumPy call
costs more than the whole expression; it computes the noise of a block of steps at once:
:data:`FIRST_BLOCK` at a reset, then doubling up to :data:`BLOCK`), :class:`RowSensor` for
``(n,)`` arrays of rows (the vector env: every row's step at once, and the first step of the
next episodes when they are drawn ahead); both evaluate the same sums in the same order, so they
agree bit for bit.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from operator import add
from typing import Any

import numpy as np

from auv_envs.settings import SettingError, check_int, check_real

__all__ = [
    "BLOCK",
    "FIRST_BLOCK",
    "MAX_ABS_NORMAL",
    "MAX_DELAY",
    "FloatSensor",
    "RowSensor",
    "SensorSpec",
    "check_field_map",
    "episode_keys",
    "sensor_spec",
    "standard_normal_pairs",
]

#: Steps of noise the single env computes at once: FIRST_BLOCK at a reset (most random-action
#: episodes are shorter; the cost of a block is mostly per call), then doubling up to BLOCK.
FIRST_BLOCK = 32
BLOCK = 256
#: Largest measurement delay [decision intervals].
MAX_DELAY = 1000
_SEED_SCALE = float(2**53)  # a uniform in [0, 1) has 53 random bits: the noise generator's seed


def check_field_map(name: str, value: Any, fields: Sequence[str], bounds: Mapping[str, float]) -> dict[str, float]:
    """``value`` as ``{field: float}`` if it maps measured fields to numbers in ``[0, bounds[field]]``."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise SettingError(
            f"{name} must be a dict {{field: value}} over the measured fields {list(fields)}, got {value!r}"
        )
    bad = sorted(str(k) for k in value if k not in fields)
    if bad:
        raise SettingError(f"{name}: unknown field(s) {bad}; measured fields: {list(fields)}")
    return {k: check_real(f"{name}[{k!r}]", v, 0.0, bounds[k], unit="SI units of the field") for k, v in value.items()}


@dataclass(frozen=True)
class SensorSpec:
    """The sensor settings of a task in field order: ``noise`` and ``bias`` per measured field, ``delay``."""

    fields: tuple[str, ...]
    noise: tuple[float, ...]
    bias: tuple[float, ...]
    delay: int

    @property
    def active(self) -> bool:
        return self.delay > 0 or any(self.noise) or any(self.bias)

    @property
    def noisy(self) -> tuple[int, ...]:
        """Indices of the fields with noise."""
        return tuple(j for j, s in enumerate(self.noise) if s > 0.0)

    @property
    def biased(self) -> tuple[int, ...]:
        return tuple(j for j, b in enumerate(self.bias) if b > 0.0)

    @property
    def draws(self) -> int:
        """Uniforms an episode takes: one per biased field, one noise seed if a field is noisy."""
        return len(self.biased) + (1 if self.noisy else 0)

    def max_error(self) -> tuple[float, ...]:
        """Per field, a bound on ``|measurement - value|``: the bias bound plus the largest noise
        the generator can give (:data:`MAX_ABS_NORMAL` times the float32 std, rounding included)."""
        return tuple(b + s * MAX_ABS_NORMAL * (1.0 + 2.0**-20) for s, b in zip(self.noise, self.bias, strict=True))


def sensor_spec(fields: Sequence[str], noise: Mapping[str, float], bias: Mapping[str, float], delay: Any) -> SensorSpec:
    """The :class:`SensorSpec` of checked maps (:func:`check_field_map`) and a delay (checked here)."""
    d = check_int("measurement_delay", delay, 0, MAX_DELAY)
    return SensorSpec(
        tuple(fields), tuple(noise.get(f, 0.0) for f in fields), tuple(bias.get(f, 0.0) for f in fields), d
    )


def _biases(spec: SensorSpec, u: np.ndarray) -> np.ndarray:
    """Per-row biases ``(m, fields)`` from the uniforms ``u`` ``(m, draws)``: ``-b + 2 b u``."""
    out = np.zeros((len(u), len(spec.fields)))
    for i, j in enumerate(spec.biased):
        b = spec.bias[j]
        out[:, j] = -b + (b - -b) * u[:, i]
    return out


# ----------------------------------------------------------------------------- the generator
_MASK64 = 2**64 - 1
_GOLDEN_INT = 0x9E3779B97F4A7C15


def _constant(value: int | float, dtype: type) -> np.ndarray:
    """A read-only 0-d array: a ufunc takes one ~0.3 us faster than the NumPy scalar of the same
    value and dtype (same loop, same result), and the generator makes ~20 such calls per block."""
    out = np.array(value, dtype=dtype)
    out.flags.writeable = False
    return out


_GOLDEN = _constant(_GOLDEN_INT, np.uint64)
_MIX1 = _constant(0xFF51AFD7ED558CCD, np.uint64)
_MIX2 = _constant(0xC4CEB9FE1A85EC53, np.uint64)
_S33 = _constant(33, np.uint64)
_S9 = _constant(9, np.uint32)
_ONE_BITS = _constant(0x3F800000, np.uint32)  # float32 1.0: with 23 random mantissa bits, a number in [1, 2)
# the 32-bit halves of a uint64 viewed as two uint32 (the low half first on little-endian machines)
_LOW, _HIGH = (0, 1) if sys.byteorder == "little" else (1, 0)
_TWO = _constant(2.0, np.float32)
_MINUS_TWO = _constant(-2.0, np.float32)
_TAU = _constant(2.0 * np.pi, np.float32)
#: The largest ``|z|`` the generator gives: ``sqrt(-2 ln 2^-23)`` in float32 (``|cos|, |sin| <= 1``
#: for all 2^23 angles, checked in the tests).
MAX_ABS_NORMAL = float(np.sqrt(_MINUS_TWO * np.log(np.float32(2.0**-23))))


def _mix(x: np.ndarray, work: np.ndarray | None = None) -> np.ndarray:
    """MurmurHash3's 64-bit finalizer on a uint64 array (wrapping arithmetic), in place (``work``:
    an array of x's shape for the shifts)."""
    t = np.empty_like(x) if work is None else work
    for multiplier in (_MIX1, _MIX2, None):
        np.right_shift(x, _S33, out=t)
        x ^= t
        if multiplier is not None:
            x *= multiplier
    return x


def _mix_int(x: int) -> int:
    """:func:`_mix` of one Python int (the same wrapping 64-bit arithmetic)."""
    x ^= x >> 33
    x = (x * 0xFF51AFD7ED558CCD) & _MASK64
    x ^= x >> 33
    x = (x * 0xC4CEB9FE1A85EC53) & _MASK64
    return x ^ (x >> 33)


def episode_keys(u: np.ndarray) -> np.ndarray:
    """The noise keys (uint64) of episodes from their seed uniforms ``u`` in [0, 1) (53 random bits)."""
    return _mix((np.asarray(u, dtype=float) * _SEED_SCALE).astype(np.uint64))


class _Buffers:
    """Work arrays of :func:`_normal_pairs` for inputs of up to ``shape`` (the first axis may be
    shorter: views of the first rows), allocated once by the sensors that call it often."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shift = np.empty(shape, dtype=np.uint64)
        self.rho = np.empty(shape, dtype=np.float32)
        self.theta = np.empty(shape, dtype=np.float32)
        self.out = np.empty((2, *shape), dtype=np.float32)


def _normal_pairs(x: np.ndarray, buffers: _Buffers | None = None) -> np.ndarray:
    """The two standard normals (float32, shape ``(2, *x.shape)``: the cos parts, the sin parts) of
    each hash input ``x = K + m G`` (a C-contiguous uint64 array, overwritten by its hash); the
    result is a view of ``buffers.out`` if given (valid until their next use)."""
    b = buffers or _Buffers(x.shape)
    m = len(x)
    halves = _mix(x, b.shift[:m]).view(np.uint32).reshape(*x.shape, 2)
    np.right_shift(halves, _S9, out=halves)
    np.bitwise_or(halves, _ONE_BITS, out=halves)
    unit = halves.view(np.float32)  # A, B in [1, 2)
    rho = np.subtract(_TWO, unit[..., _HIGH], out=b.rho[:m])  # 2 - A in (0, 1], exact; contiguous
    np.log(rho, out=rho)
    np.multiply(rho, _MINUS_TWO, out=rho)
    np.sqrt(rho, out=rho)
    theta = np.multiply(unit[..., _LOW], _TAU, out=b.theta[:m])
    out = b.out[:, :m]
    np.cos(theta, out=out[0])
    np.sin(theta, out=out[1])
    out *= rho
    return out


def standard_normal_pairs(keys: np.ndarray, counters: np.ndarray) -> np.ndarray:
    """The normal pairs (float32, ``(2, ...)``: cos parts, sin parts) of hash number ``counters`` of
    the episodes ``keys`` (broadcast uint64 arrays): ``m = k P + q`` is hash ``q`` of step ``k``
    (module docstring)."""
    x = np.asarray(keys, dtype=np.uint64) + np.asarray(counters, dtype=np.uint64) * _GOLDEN
    return _normal_pairs(np.ascontiguousarray(x))


def _padded_std(spec: SensorSpec) -> np.ndarray:
    """The noisy fields' stds as float32, padded with 0 to an even count (the hashes' pairs)."""
    std = [spec.noise[j] for j in spec.noisy]
    return np.array(std + [0.0] * (len(std) % 2), dtype=np.float32)


# ----------------------------------------------------------------------------- one row, floats
class FloatSensor:
    """The stage for one row on floats: :meth:`start` at a reset, :meth:`measure` at every step."""

    def __init__(self, spec: SensorSpec) -> None:
        self.spec = spec
        self._noisy = list(spec.noisy)
        c = len(self._noisy)
        self._pairs = (c + 1) // 2
        self._std = _padded_std(spec)
        # hash-input offsets (k P + q) G of a block's (step, pair), from the block's first step
        self._offsets = np.arange(BLOCK * self._pairs, dtype=np.uint64) * _GOLDEN
        self._buffers = _Buffers((BLOCK * self._pairs,))
        self._all_noisy = c == len(spec.fields)
        self._biased = bool(spec.biased)
        self._d = spec.delay
        self._ring_size = spec.delay + 1
        self._plain = self._all_noisy and not self._biased
        self._bias = [0.0] * len(spec.fields)
        self._ring: list[tuple] = []
        self._z: list[list[float]] = []  # float32(std) z of the steps [first, first + len(z))
        self._first = 0
        self._key = 0
        self.measurement0: tuple = ()  #: the episode's measurement 0 (the reset's observed fields)

    def start(self, u: np.ndarray, values: tuple) -> tuple:
        """A new episode from its sensor uniforms ``u`` ``(draws,)``; returns measurement 0 of the true ``values``."""
        spec = self.spec
        if self._biased:  # the rows' expression -b + (b - -b) u, on floats
            u_list = u.tolist()
            self._bias = [0.0] * len(spec.fields)
            for i, j in enumerate(spec.biased):
                b = spec.bias[j]
                self._bias[j] = -b + (b - -b) * u_list[i]
        if self._noisy:
            self._key = _mix_int(int(float(u[-1]) * _SEED_SCALE))
            self._block(0, FIRST_BLOCK)
        m = self.measurement0 = self._measurement(values, 0)
        self._ring = [m] * (self._d + 1)
        return m

    def _block(self, k: int, size: int) -> None:
        """The scaled noise of the steps ``[k, k + size)``, as the rows compute it."""
        p = self._pairs
        x = self._offsets[: size * p] + ((self._key + k * p * _GOLDEN_INT) & _MASK64)
        pairs = _normal_pairs(x, self._buffers).reshape(2, size, p).transpose(1, 2, 0)  # (step, pair, cos/sin)
        z = np.multiply(pairs, self._std.reshape(p, 2), order="C").reshape(size, 2 * p)
        self._z = z[:, : len(self._noisy)].tolist()
        self._first = k

    def _measurement(self, values: tuple, k: int) -> tuple:
        if not self._noisy:
            return tuple(map(add, values, self._bias)) if self._biased else tuple(values)
        z = self._z
        i = k - self._first
        if i == len(z):  # the next block: doubling, up to BLOCK
            self._block(k, min(BLOCK, 2 * i))
            z, i = self._z, 0
        if self._all_noisy:
            return tuple(map(add, map(add, values, self._bias), z[i]) if self._biased else map(add, values, z[i]))
        out = list(map(add, values, self._bias)) if self._biased else list(values)
        for j, n in zip(self._noisy, z[i], strict=True):
            out[j] += n
        return tuple(out)

    def measure(self, values: tuple, k: int) -> tuple:
        """The observed fields at step ``k`` (>= 1): measurement ``k - d`` of the delay line."""
        if self._plain:  # every field noisy, no bias: _measurement's first case, inline
            z = self._z
            i = k - self._first
            if i == len(z):
                self._block(k, min(BLOCK, 2 * i))
                z, i = self._z, 0
            m = tuple(map(add, values, z[i]))
        else:
            m = self._measurement(values, k)
        n = self._ring_size
        if n == 1:
            return m
        ring = self._ring
        ring[k % n] = m
        return ring[(k - self._d) % n]


# ----------------------------------------------------------------------------- n rows, arrays
class RowSensor:
    """The stage for ``n`` rows (fields as ``(n,)`` arrays): :meth:`prepare` draws the next episodes
    of some rows (ahead of their reset, or just before), :meth:`start` begins them, :meth:`record`
    once per step for every row, :meth:`observed` for the current observed fields.

    :meth:`record` computes the noise of every row's step ``k`` from its key (one hash per pair of
    noisy fields and row), as the single env computes it; :meth:`prepare` computes the next
    episodes' step-0 noise (the reset's measurement). Nothing else is per episode: a reset only
    switches the row's key, so short episodes (random actions) cost no more than long ones."""

    def __init__(self, spec: SensorSpec, n: int) -> None:
        self.spec = spec
        self.n = n
        m = len(spec.fields)
        self._noisy = list(spec.noisy)
        c = len(self._noisy)
        p = self._pairs = (c + 1) // 2
        self._std = _padded_std(spec).reshape(p, 2, 1)
        self._bias = np.zeros((m, n)) if spec.biased else None
        self._next_bias = np.zeros((m, n)) if spec.biased else None
        self._ring = np.zeros((spec.delay + 1, m, n))
        self._slot = 0  # the ring slot of the newest measurement (all rows step together)
        self._all_noisy = c == m
        # per row and pair q, K + q G (the hash input at step 0); the next episodes' ones
        self._keys = np.zeros((p, n), dtype=np.uint64)
        self._next_keys = np.zeros((p, n), dtype=np.uint64)
        self._next_noise = np.zeros((c, n), dtype=np.float32)  # the next episodes' step-0 noise
        self._pair_offsets = (np.arange(p, dtype=np.uint64) * _GOLDEN)[:, None]
        self._stride = _constant(p * _GOLDEN_INT & _MASK64, np.uint64)  # one step: P G
        self._step_k = np.empty(n, dtype=np.uint64)
        self._x = np.empty((p, n), dtype=np.uint64)
        self._noise = np.empty((2 * p, n), dtype=np.float32)
        self._buffers = _Buffers((p, n))
        # start() moves the restarting rows' entries by flat index, field f of row i at f n + i: a
        # 1-d take/put costs ~0.5 us where the 2-d index [:, rows] on the same entries costs ~3.
        self._field_offsets = (np.arange(m) * n)[:, None]

    def _scaled(self, x: np.ndarray, out: np.ndarray, buffers: _Buffers | None = None) -> np.ndarray:
        """float32(std) z ``(2P, rows)`` (noisy field 2q + e) of the hash inputs ``x`` ``(P, rows)``."""
        pairs = _normal_pairs(x, buffers)  # (cos/sin, pair, rows)
        p, rows = x.shape
        np.multiply(pairs.transpose(1, 0, 2), self._std, out=out.reshape(p, 2, rows))
        return out

    def prepare(self, rows: np.ndarray, u: np.ndarray) -> None:
        """The next episodes of ``rows`` from their sensor uniforms ``u`` ``(len(rows), draws)``: bias,
        noise key and the noise of their step 0 (used by the next :meth:`start` of these rows)."""
        if self._next_bias is not None:
            self._next_bias[:, rows] = _biases(self.spec, u).T
        if self._noisy:
            keys = episode_keys(u[:, -1]) + self._pair_offsets  # (P, len(rows))
            self._next_keys[:, rows] = keys
            out = np.empty((2 * self._pairs, len(rows)), dtype=np.float32)
            self._next_noise[:, rows] = self._scaled(keys, out)[: len(self._noisy)]  # hashes keys in place

    def start(self, rows: np.ndarray, values: Any) -> None:
        """Begin the prepared episodes in ``rows``; ``values`` ``(fields, n)`` are the true fields of
        every row (only ``rows`` are read)."""
        m = len(rows)
        index = (self._field_offsets + rows).ravel()  # (fields, m), flat
        first = np.asarray(values).take(index)  # a new array, (fields, m) flat
        if self._bias is not None:
            bias = self._next_bias.take(index)
            self._bias.put(index, bias)
            first += bias
        if self._noisy:
            keys = index[: self._pairs * m]  # the first P fields' entries index the P key rows
            self._keys.put(keys, self._next_keys.take(keys))
            noise = self._next_noise.take(index[: len(self._noisy) * m])  # (noisy fields, m) flat
            if self._all_noisy:
                first += noise
            else:
                first.reshape(-1, m)[self._noisy] += noise.reshape(-1, m)
        # Every slot of the delay line holds measurement 0: a put per slot for short lines (two puts
        # cost a quarter of the 2-d index below), the 2-d index for long ones (up to MAX_DELAY + 1).
        if len(self._ring) <= 3:
            for slot in self._ring:
                slot.put(index, first)
        else:
            self._ring.reshape(len(self._ring), -1)[:, index] = first

    def record(self, values: Any, k: np.ndarray) -> None:
        """The measurement of every row at its step ``k`` (int64, >= 1) into the delay line;
        ``values`` ``(fields, n)`` (an array or a sequence of rows)."""
        self._slot = (self._slot + 1) % (self.spec.delay + 1)
        out = self._ring[self._slot]
        if not self._noisy:
            if self._bias is None:
                np.copyto(out, values)
            else:
                np.add(values, self._bias, out=out)
            return
        kp = np.multiply(np.asarray(k, dtype=np.int64).view(np.uint64), self._stride, out=self._step_k)
        x = np.add(self._keys, kp, out=self._x)
        noise = self._scaled(x, self._noise, self._buffers)[: len(self._noisy)]
        if self._all_noisy:
            if self._bias is None:
                np.add(values, noise, out=out)
            else:
                np.add(values, self._bias, out=out)
                out += noise
        else:
            if self._bias is None:
                np.copyto(out, values)
            else:
                np.add(values, self._bias, out=out)
            out[self._noisy] += noise

    def observed(self) -> np.ndarray:
        """The observed fields ``(fields, n)``: the measurement ``d`` steps back (a view of the
        delay line, valid until the next :meth:`record`)."""
        d = self.spec.delay
        return self._ring[(self._slot - d) % (d + 1)]
