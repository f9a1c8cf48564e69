"""Broadband wave from a spectrum: the Pierson-Moskowitz spectrum and its sum-of-harmonics realisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from auv_envs.models.waves import GRAVITY, WaveDisturbance, pierson_moskowitz, wave_components


@pytest.mark.parametrize("H_s", [0.5, 2.0])
def test_pierson_moskowitz_has_the_significant_height_and_modal_frequency(H_s: float) -> None:
    # H_s = 4 sqrt(m0) (the significant wave height of a narrow-band sea), by adaptive quadrature of the spectrum.
    m0, _ = scipy.integrate.quad(lambda w: float(pierson_moskowitz(w, H_s)), 1e-3, 50.0, limit=200)
    assert 4.0 * math.sqrt(m0) == pytest.approx(H_s, rel=2e-3)
    w = np.linspace(0.05, 5.0, 20001)
    w_peak = w[np.argmax(pierson_moskowitz(w, H_s))]
    assert w_peak == pytest.approx((4.0 * 3.11 / (5.0 * H_s**2)) ** 0.25, abs=5e-4)
    assert pierson_moskowitz(0.0, H_s) == 0.0


def test_components_realise_the_spectrum() -> None:
    """Equal spacing: a_k = sqrt(2 S(w_k) dw) at the bin midpoints; the summed force's variance
    over a long time is the gain squared times sum a_k^2 / 2, which approaches the spectrum's
    energy in the range (midpoint rule)."""
    H_s, K, gain = 1.2, 60, 3.0
    waves = wave_components(significant_height=H_s, force_per_metre=gain, moment_per_metre=0.5, n_components=K, seed=1)
    assert len(waves) == K and all(isinstance(c, WaveDisturbance) for c in waves)
    f = np.array([c.frequency for c in waves])
    df = np.diff(f)
    np.testing.assert_allclose(df, df[0], rtol=1e-9)
    w0 = (4.0 * 3.11 / (5.0 * H_s**2)) ** 0.25  # the default range: 0.5 w0 .. 3 w0
    np.testing.assert_allclose([f[0] - df[0] / 2, f[-1] + df[0] / 2], np.array([0.5, 3.0]) * w0 / (2 * np.pi))
    dw = 2 * np.pi * df[0]
    a = np.array([c.force_amplitude for c in waves]) / gain
    np.testing.assert_allclose(a, np.sqrt(2 * pierson_moskowitz(2 * np.pi * f, H_s) * dw), rtol=1e-12)
    np.testing.assert_allclose([c.moment_amplitude for c in waves], 0.5 * a, rtol=1e-12)
    # The force over 100 envelope periods 2 pi / dw: the harmonics' cross terms average out.
    t = np.arange(0.0, 100 * 2 * np.pi / dw, 0.2)
    force = sum(c.force_moment(t)[0] for c in waves)
    assert abs(force.mean()) <= 1e-3 * force.std()
    assert np.var(force) == pytest.approx(gain**2 * np.sum(a**2) / 2, rel=1e-3)
    energy, _ = scipy.integrate.quad(lambda w: float(pierson_moskowitz(w, H_s)), 0.5 * w0, 3.0 * w0)
    assert np.sum(a**2) / 2 == pytest.approx(energy, rel=1e-4)
    # The default range holds about 98.5 % of the spectrum's energy (about (H_s / 4)^2 in all).
    total, _ = scipy.integrate.quad(lambda w: float(pierson_moskowitz(w, H_s)), 1e-3, 50.0, limit=200)
    assert energy / total == pytest.approx(0.985, abs=0.001)


def test_phases_are_seeded_and_force_and_moment_are_coherent() -> None:
    kwargs = {"significant_height": 1.0, "force_per_metre": 1.0, "moment_per_metre": 0.2, "n_components": 8}
    a, b, c = wave_components(seed=4, **kwargs), wave_components(seed=4, **kwargs), wave_components(seed=5, **kwargs)
    assert a == b and a != c
    phases = np.array([w.force_phase for w in a])
    np.testing.assert_array_equal(phases, np.random.default_rng(4).uniform(0, 2 * np.pi, 8))
    assert all(w.moment_phase == w.force_phase for w in a)


def test_depth_attenuation_and_a_callable_spectrum() -> None:
    """A flat spectrum S = 0.01 m^2 s: equal elevation amplitudes, scaled by exp(-w^2 d / g)."""
    waves = wave_components(
        lambda w: np.full_like(w, 0.01), force_per_metre=2.0, moment_per_metre=0.0,
        n_components=4, frequency_range=(0.1, 0.5), depth=3.0, seed=0,
    )  # fmt: skip
    f = np.array([c.frequency for c in waves])
    np.testing.assert_allclose(f, [0.15, 0.25, 0.35, 0.45])
    dw = 2 * np.pi * 0.1
    expected = 2.0 * math.sqrt(2 * 0.01 * dw) * np.exp(-((2 * np.pi * f) ** 2) * 3.0 / GRAVITY)
    np.testing.assert_allclose([c.force_amplitude for c in waves], expected, rtol=1e-12)
    assert all(c.moment_amplitude == 0.0 for c in waves)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((), {}, "needs significant_height"),
        ((), {"significant_height": -1.0}, "significant_height must be"),
        ((lambda w: w,), {}, "needs frequency_range"),
        ((lambda w: w,), {"significant_height": 1.0, "frequency_range": (0.1, 1.0)}, "has its own"),
        ((lambda w: -w,), {"frequency_range": (0.1, 1.0)}, "finite values >= 0"),
        (("jonswap",), {}, "must be .pierson-moskowitz. or a callable"),
        ((), {"significant_height": 1.0, "n_components": 0}, "n_components must be"),
        ((), {"significant_height": 1.0, "frequency_range": (0.5, 0.2)}, "0 < f_lo < f_hi"),
        ((), {"significant_height": 1.0, "depth": -1.0}, "depth must be"),
        ((), {"significant_height": 1.0, "moment_per_metre": math.nan}, "moment_per_metre must be"),
    ],
)
def test_bad_arguments_are_refused(args: tuple, kwargs: dict, match: str) -> None:
    base = {"force_per_metre": 1.0, "moment_per_metre": 0.1}
    with pytest.raises(ValueError, match=match):
        wave_components(*args, **(base | kwargs))
