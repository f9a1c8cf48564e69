"""Wave disturbance of the BAUV yaw plane: one harmonic (thesis Remark 2) or a finite sum of them.

Pure numpy (no gymnasium). The plant is linear in the disturbance, so the exact sampled-data
map of a sum of harmonics is the sum of each harmonic's exact map (superposition): every
component gets its own two-state oscillator in the augmented generator of
:mod:`auv_envs.models.bauv`, the same exact treatment as a single wave.

* :class:`WaveDisturbance`: one harmonic lateral force and yaw moment (Remark 2);
* a *wave* is ``None``, a :class:`WaveDisturbance` or a tuple of them (their sum);
  :func:`wave_harmonics` gives its components, :func:`wave_state` the oscillator state
  ``(sin w_1 t, cos w_1 t, ..., sin w_K t, cos w_K t)`` the sampled-data maps act on;
* :func:`wave_components`: K harmonics realising a wave spectrum (the sum-of-harmonics
  realisation of marine simulators, Fossen, *Handbook of Marine Craft Hydrodynamics and Motion
  Control*, 2011, chapter 8, wave spectra and their realisation), e.g. Pierson-Moskowitz (:func:`pierson_moskowitz`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import TypeAlias

import numpy as np

__all__ = [
    "GRAVITY",
    "Wave",
    "WaveDisturbance",
    "pierson_moskowitz",
    "wave_components",
    "wave_harmonics",
    "wave_state",
]

#: Acceleration of gravity [m/s^2] (deep-water dispersion ``k = w^2 / g``, Pierson-Moskowitz).
GRAVITY = 9.81


@dataclass(frozen=True)
class WaveDisturbance:
    """Periodic lateral wave force and yaw moment (thesis Remark 2, section 6.3).

    ``F_w(t) = force_amplitude * sin(2 pi frequency t + force_phase)`` [N] and
    ``M_w(t) = moment_amplitude * sin(2 pi frequency t + moment_phase)`` [N m], added to the
    net fin force and moment. When ``frequency`` is a multiple of the fin frequency its
    sampled effect is a constant disturbance vector (what the servoregulator of ch. 6 rejects).
    """

    force_amplitude: float = 0.0
    moment_amplitude: float = 0.0
    frequency: float = 8.0
    force_phase: float = 0.0
    moment_phase: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if not math.isfinite(getattr(self, f.name)):
                raise ValueError(f"wave {f.name} must be finite, got {getattr(self, f.name)!r}")
        if self.frequency <= 0:
            raise ValueError(f"wave frequency must be > 0 Hz, got {self.frequency}")

    def force_moment(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Wave force [N] and moment [N m] at time(s) ``t`` [s]."""
        wt = 2.0 * np.pi * self.frequency * np.asarray(t, dtype=float)
        return (
            self.force_amplitude * np.sin(wt + self.force_phase),
            self.moment_amplitude * np.sin(wt + self.moment_phase),
        )

    def input_matrix(self) -> np.ndarray:
        """2x2 matrix ``W`` with ``(F_w, M_w) = W @ (sin wt, cos wt)``."""
        return np.array(
            [
                [
                    self.force_amplitude * math.cos(self.force_phase),
                    self.force_amplitude * math.sin(self.force_phase),
                ],
                [
                    self.moment_amplitude * math.cos(self.moment_phase),
                    self.moment_amplitude * math.sin(self.moment_phase),
                ],
            ]
        )


#: A wave: one harmonic or a tuple of harmonics (their sum); ``None`` is no wave.
Wave: TypeAlias = WaveDisturbance | tuple[WaveDisturbance, ...]


def wave_harmonics(wave: WaveDisturbance | Sequence[WaveDisturbance] | None) -> tuple[WaveDisturbance, ...]:
    """The components of ``wave``: ``()`` for None, ``(wave,)`` for one harmonic, the tuple of a
    non-empty sequence (list or tuple) of :class:`WaveDisturbance` (their sum). An empty sequence
    is refused (``None`` means no wave), as is anything else (naming the bad entry's index)."""
    if wave is None:
        return ()
    if isinstance(wave, WaveDisturbance):
        return (wave,)
    if not isinstance(wave, list | tuple):
        raise TypeError(f"wave must be a WaveDisturbance, a list/tuple of them or None, got {type(wave).__name__}")
    if not wave:
        raise ValueError("wave: an empty sequence; give None for no wave, or at least one WaveDisturbance")
    for i, component in enumerate(wave):
        if not isinstance(component, WaveDisturbance):
            raise TypeError(f"wave[{i}] must be a WaveDisturbance, got {type(component).__name__}")
    return tuple(wave)


def wave_state(wave: WaveDisturbance | Sequence[WaveDisturbance] | None, t: float) -> np.ndarray:
    """The wave oscillator state at time ``t`` [s], ``(sin w_1 t, cos w_1 t, ..., sin w_K t, cos w_K t)``
    with ``w_j = 2 pi frequency_j``: the ``s`` of :meth:`SampledDataModel.step` (``Ew @ s``)."""
    out = []
    for component in wave_harmonics(wave):
        wt = 2.0 * np.pi * component.frequency * t
        out += (math.sin(wt), math.cos(wt))
    return np.array(out)


def pierson_moskowitz(omega: np.ndarray | float, significant_height: float) -> np.ndarray:
    """Pierson-Moskowitz wave spectrum ``S(w) = A w^-5 exp(-B w^-4)`` [m^2 s / rad] at ``omega``
    [rad/s] (one-sided; the form in Fossen 2011, chapter 8): ``A = 8.1e-3 g^2``, ``B = 3.11 / H_s^2``
    for the significant wave height ``H_s`` [m]. Its modal frequency is ``(4 B / 5)^(1/4)`` and
    its zeroth moment ``A / (4 B)``, about ``H_s^2 / 16``."""
    if not (math.isfinite(significant_height) and significant_height > 0.0):
        raise ValueError(f"significant_height must be a finite number > 0 m, got {significant_height!r}")
    omega = np.asarray(omega, dtype=float)
    A, B = 8.1e-3 * GRAVITY**2, 3.11 / significant_height**2
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        return np.where(omega > 0.0, A * omega**-5.0 * np.exp(-B * omega**-4.0), 0.0)


def wave_components(
    spectrum: str | Callable[[np.ndarray], np.ndarray] = "pierson-moskowitz",
    *,
    force_per_metre: float,
    moment_per_metre: float,
    significant_height: float | None = None,
    n_components: int = 10,
    frequency_range: tuple[float, float] | None = None,
    depth: float = 0.0,
    seed: int | np.random.Generator | None = None,
) -> tuple[WaveDisturbance, ...]:
    """``n_components`` harmonics whose sum realises a wave spectrum: a broadband ``wave=``.

    Sum-of-harmonics realisation (Fossen 2011, chapter 8): equal frequency spacing over
    ``frequency_range = (f_lo, f_hi)`` [Hz], ``dw = 2 pi (f_hi - f_lo) / K``, the midpoints
    ``w_k = 2 pi f_lo + (k - 1/2) dw``, wave-elevation amplitudes ``a_k = sqrt(2 S(w_k) dw)`` [m]
    and phases ``eps_k`` uniform in ``[0, 2 pi)`` from ``np.random.default_rng(seed)``. With
    equal spacing the envelope of the sum repeats after ``2 pi / dw`` s: use enough components
    for that to exceed the episode (Fossen's caveat; more components, longer period).

    ``spectrum``: ``"pierson-moskowitz"`` (:func:`pierson_moskowitz`, needs
    ``significant_height`` [m]; default range ``0.5 w_0 .. 3 w_0`` around its modal frequency
    ``w_0``, about 98.5 % of its energy) or a callable ``S(w)`` [m^2 s / rad] of ``w`` [rad/s]
    (one-sided; ``frequency_range`` is then required).

    Modelling assumption (not from the thesis, which has only the periodic wave of Remark 2):
    the lateral force and yaw moment on the vehicle are proportional to the wave elevation with
    constant real gains ``force_per_metre`` [N/m] and ``moment_per_metre`` [N m/m] (a
    frequency-independent force RAO), attenuated with the submergence ``depth`` [m] as
    ``exp(-k_k depth)`` (deep-water wave number ``k_k = w_k^2 / g``). So component ``k`` is
    ``WaveDisturbance(force_per_metre a_k e^(-k_k depth), moment_per_metre a_k e^(-k_k depth),
    w_k / (2 pi), eps_k, eps_k)``: force and moment in phase, driven by one elevation. Without
    attenuation the summed force has variance ``force_per_metre^2 sum_k S(w_k) dw``, for the
    whole Pierson-Moskowitz spectrum about ``(force_per_metre H_s / 4)^2``. The frequencies are
    used as the encounter frequencies (no Doppler shift for the forward speed is applied).
    """
    K = n_components
    if isinstance(K, bool) or not isinstance(K, int | np.integer) or not 1 <= K <= 1000:
        raise ValueError(f"n_components must be an integer in [1, 1000], got {n_components!r}")
    for name, value in (("force_per_metre", force_per_metre), ("moment_per_metre", moment_per_metre)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not (math.isfinite(depth) and depth >= 0.0):
        raise ValueError(f"depth must be a finite number >= 0 m, got {depth!r}")
    if spectrum == "pierson-moskowitz":
        if significant_height is None:
            raise ValueError('spectrum="pierson-moskowitz" needs significant_height=... [m]')
        H_s = float(significant_height)
        density: Callable[[np.ndarray], np.ndarray] = lambda w: pierson_moskowitz(w, H_s)  # noqa: E731
        if frequency_range is None:
            w0 = (4.0 * 3.11 / (5.0 * H_s**2)) ** 0.25
            frequency_range = (0.5 * w0 / (2.0 * math.pi), 3.0 * w0 / (2.0 * math.pi))
    elif callable(spectrum):
        if significant_height is not None:
            raise ValueError("significant_height is for the Pierson-Moskowitz spectrum; a callable S(w) has its own")
        if frequency_range is None:
            raise ValueError("a callable spectrum needs frequency_range=(f_lo, f_hi) [Hz]")
        density = spectrum
    else:
        raise ValueError(f'spectrum must be "pierson-moskowitz" or a callable S(omega), got {spectrum!r}')
    f_lo, f_hi = (float(f) for f in frequency_range)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0.0 < f_lo < f_hi):
        raise ValueError(f"frequency_range must be (f_lo, f_hi) with 0 < f_lo < f_hi [Hz], got {frequency_range!r}")
    dw = 2.0 * math.pi * (f_hi - f_lo) / K
    omega = 2.0 * math.pi * f_lo + (np.arange(K) + 0.5) * dw
    S = np.asarray(density(omega), dtype=float)
    if S.shape != omega.shape or not (np.isfinite(S).all() and (S >= 0.0).all()):
        raise ValueError(f"the spectrum must give finite values >= 0 of shape {omega.shape} at the frequencies")
    amplitude = np.sqrt(2.0 * S * dw) * np.exp(-(omega**2) * depth / GRAVITY)
    phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, K)
    return tuple(
        WaveDisturbance(force_per_metre * a, moment_per_metre * a, w / (2.0 * math.pi), eps, eps)
        for a, w, eps in zip(amplitude.tolist(), omega.tolist(), phases.tolist(), strict=True)
    )
