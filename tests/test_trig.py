"""auv_envs.trig: sine and cosine from one tan, against NumPy's sin and cos."""

from __future__ import annotations

import numpy as np
import pytest

from auv_envs.references import Sinusoid
from auv_envs.trig import cos_sin_from_half_angle, sin_from_half_angle

EPS = np.finfo(float).eps
TINY = np.finfo(float).tiny


def angles() -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.concatenate(
        (
            rng.uniform(-100.0, 100.0, 200_000),
            rng.uniform(-1e-3, 1e-3, 10_000),
            np.arange(-50, 51) * np.pi,  # zeros of sin: the relative error is what matters there
            np.arange(-50, 51) * np.pi + 0.5 * np.pi,  # zeros of cos, where D - 1 cancels
            [0.0, -0.0, 1e-300, 5e-324, 1e6, 1e10],
        )
    )


def test_sin_from_half_angle_is_within_4_ulp_of_np_sin() -> None:
    x = angles()
    ref = np.sin(x)
    got = sin_from_half_angle(0.5 * x)
    assert np.all(np.abs(got - ref) <= 4 * EPS * np.maximum(np.abs(ref), TINY))
    assert sin_from_half_angle(0.25) == pytest.approx(np.sin(0.5), rel=4 * EPS)  # floats too


def test_cos_sin_from_half_angle_matches_np_cos_and_sin() -> None:
    x = angles()
    c, s = np.empty_like(x), np.empty_like(x)
    cos_sin_from_half_angle(0.5 * x, c, s)
    ref_s, ref_c = np.sin(x), np.cos(x)
    assert np.all(np.abs(s - ref_s) <= 4 * EPS * np.maximum(np.abs(ref_s), TINY))
    assert np.all(np.abs(c - ref_c) <= 4 * EPS)  # absolute: cos = D - 1 near cos = 0
    large = np.abs(ref_c) >= 0.5
    assert np.all(np.abs(c - ref_c)[large] <= 4 * EPS * np.abs(ref_c[large]))


def test_sinusoid_values_equal_the_plain_formula_to_round_off() -> None:
    command = Sinusoid(amplitude=0.3, angular_frequency=0.7, ramp_rate=0.2, phase=0.4)
    k = np.arange(2000, dtype=float)
    T = 0.25
    t = k * T
    plain = 0.3 * (1.0 - np.exp(-0.2 * t)) * np.sin(0.7 * t + 0.4)
    np.testing.assert_allclose(command.values(k, T), plain, rtol=0, atol=8 * EPS * 0.3)
