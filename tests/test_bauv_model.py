"""BAUV yaw plant: exact discretization, transfer function, thesis figures, perturbation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from auv_envs.models import bauv as bauv_model
from auv_envs.models import bauv_batched
from auv_envs.models import remus as remus_model
from auv_envs.models.bauv import (
    PLANT_FACTOR_NAMES,
    BAUVParameters,
    BAUVYawModel,
    WaveDisturbance,
    draw_plant_factors,
    fin_force_moment,
    perturb_parameters,
    sampled_data_model,
)
from auv_envs.models.uncertainty import factors_from_uniforms
from auv_envs.models.waves import wave_components, wave_state

THESIS_POLES = (0.8715, 1.0000, 1.0864)


def independent_rhs(params: BAUVParameters, beta: float, wave=None):
    """Right-hand side of (2.8) written out from the raw parameters (no model code reused).

    ``wave``: None, a WaveDisturbance or a sequence of them, whose forces and moments are summed."""
    p = params
    mass = np.array([[p.m - p.Y_vdot, p.m * p.X_G - p.Y_rdot], [p.m * p.X_G - p.N_vdot, p.Iz - p.N_rdot]])
    damping = np.array([[p.Y_v * p.U, p.Y_r * p.U - p.m * p.U], [p.N_v * p.U, p.N_r * p.U - p.m * p.X_G * p.U]])
    w = 2 * np.pi * p.fin_frequency
    fa, fb, ma, mb = (np.array(v) for v in (p.f_a, p.f_b, p.m_a, p.m_b))
    waves = () if wave is None else (wave,) if isinstance(wave, WaveDisturbance) else tuple(wave)

    def series(t: float, c: np.ndarray) -> float:
        total = c[0]
        for n in range(1, (len(c) - 1) // 2 + 1):
            total += c[2 * n - 1] * np.sin(n * w * t) + c[2 * n] * np.cos(n * w * t)
        return total

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        fy = series(t, fa) + beta * series(t, fb)
        my = series(t, ma) + beta * series(t, mb)
        F, M = p.n_fins * fy, p.n_fins * (p.fin_offset * fy + my)
        for c in waves:
            ww = 2 * np.pi * c.frequency * t
            F += c.force_amplitude * np.sin(ww + c.force_phase)
            M += c.moment_amplitude * np.sin(ww + c.moment_phase)
        vr_dot = np.linalg.solve(mass, damping @ x[:2] + np.array([F, M]))
        return np.array([vr_dot[0], vr_dot[1], x[1]])

    return rhs


def reference_solution(params, beta, x0, t0, T, t_eval=None, wave=None):
    sol = scipy.integrate.solve_ivp(
        independent_rhs(params, beta, wave),
        (t0, t0 + T),
        x0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-15,
        t_eval=t_eval,
    )
    assert sol.success
    return sol


@pytest.mark.parametrize("fin_offset", [0.01, 0.03944])
@pytest.mark.parametrize("beta", [0.0, 0.3, -0.6])
def test_exact_discretization_matches_solve_ivp(fin_offset: float, beta: float) -> None:
    params = BAUVParameters(fin_offset=fin_offset)
    sd = sampled_data_model(params)
    x0 = np.array([0.05, -0.02, 0.3])
    t0 = 7 * sd.T  # any decision instant: phi(kT) = phi(0)
    sol = reference_solution(params, beta, x0, t0, sd.T)
    exact = sd.step(x0, beta)
    assert np.linalg.norm(exact - sol.y[:, -1]) <= 1e-8 * np.linalg.norm(sol.y[:, -1])


@pytest.mark.parametrize("fin_offset", [0.01, 0.03944])
def test_intersample_response_matches_solve_ivp(fin_offset: float) -> None:
    model = BAUVYawModel(BAUVParameters(fin_offset=fin_offset))
    x0, beta, t0 = np.array([0.02, 0.01, -0.1]), 0.25, 3 * model.T
    resp = model.intersample(x0, beta, t0, n_points=17)
    sol = reference_solution(model.params, beta, x0, t0, model.T, t_eval=resp.t)
    err = np.linalg.norm(resp.x - sol.y.T, axis=1)
    assert np.all(err <= 1e-8 * np.linalg.norm(sol.y.T, axis=1))
    # Force and moment at the intersample points: the Fourier series (2.5) directly.
    w = 2 * np.pi * model.params.fin_frequency
    fy = [np.dot(model.params.f_a, basis(t, w)) + beta * np.dot(model.params.f_b, basis(t, w)) for t in resp.t]
    np.testing.assert_allclose(resp.force, fy, rtol=1e-12, atol=1e-12)


def basis(t: float, w: float, n: int = 4) -> np.ndarray:
    out = [1.0]
    for k in range(1, n + 1):
        out += [np.sin(k * w * t), np.cos(k * w * t)]
    return np.array(out)


def test_multi_cycle_decision_interval_matches_solve_ivp() -> None:
    params = BAUVParameters()
    sd = sampled_data_model(params, cycles_per_decision=3)
    assert sd.T == pytest.approx(3 / 8)
    x0 = np.array([0.0, 0.01, 0.0])
    sol = reference_solution(params, 0.1, x0, 0.0, sd.T)
    assert np.linalg.norm(sd.step(x0, 0.1) - sol.y[:, -1]) <= 1e-8 * np.linalg.norm(sol.y[:, -1])


def test_wave_disturbance_is_exact_at_any_frequency() -> None:
    wave = WaveDisturbance(force_amplitude=3.0, moment_amplitude=0.4, frequency=2.7, force_phase=0.3, moment_phase=-1)
    params = BAUVParameters()
    sd = sampled_data_model(params, wave=wave)
    x0, beta, t0 = np.array([0.01, 0.0, 0.2]), -0.2, 5 * sd.T
    ww = 2 * np.pi * wave.frequency * t0
    exact = sd.step(x0, beta, np.array([np.sin(ww), np.cos(ww)]))
    sol = reference_solution(params, beta, x0, t0, sd.T, wave=wave)
    assert np.linalg.norm(exact - sol.y[:, -1]) <= 1e-8 * np.linalg.norm(sol.y[:, -1])


#: A broadband wave: 5 harmonics of a Pierson-Moskowitz spectrum (0.08-0.5 Hz) plus one between
#: the fin harmonics, at unequal amplitudes and phases.
WAVES = wave_components(significant_height=1.5, force_per_metre=4.0, moment_per_metre=-0.6, n_components=5, seed=3)
WAVES += (WaveDisturbance(force_amplitude=0.7, moment_amplitude=0.05, frequency=13.3, force_phase=-2.0),)


def oscillator(waves, t: float) -> np.ndarray:
    """(sin w_1 t, cos w_1 t, ..., sin w_K t, cos w_K t), written out."""
    return np.concatenate([[np.sin(2 * np.pi * c.frequency * t), np.cos(2 * np.pi * c.frequency * t)] for c in waves])


@pytest.mark.parametrize("cycles", [1, 3])
def test_a_sum_of_harmonics_is_exact(cycles: int) -> None:
    """Superposition: the exact map of a wave sum against a tight integration of the summed force."""
    params = BAUVParameters(fin_offset=0.03944)
    sd = sampled_data_model(params, cycles, wave=list(WAVES))
    assert sd.Ew.shape == (3, 2 * len(WAVES))
    x0, beta, t0 = np.array([0.01, -0.004, 0.2]), 0.15, 11 * sd.T
    exact = sd.step(x0, beta, oscillator(WAVES, t0))
    np.testing.assert_array_equal(oscillator(WAVES, t0), wave_state(WAVES, t0))
    sol = reference_solution(params, beta, x0, t0, sd.T, wave=WAVES)
    assert np.linalg.norm(exact - sol.y[:, -1]) <= 1e-10 * np.linalg.norm(sol.y[:, -1])
    # The sum's map is the sum of the harmonics' maps, and each one's is the single-wave map.
    single = [sampled_data_model(params, cycles, wave=c).Ew for c in WAVES]
    np.testing.assert_allclose(sd.Ew, np.concatenate(single, axis=1), rtol=1e-12, atol=1e-15)
    # And the intersample states and loads (exact at every point) against the same integration.
    model = BAUVYawModel(params, cycles, list(WAVES))
    assert model.wave == WAVES
    resp = model.intersample(x0, beta, t0, n_points=9)
    sol = reference_solution(params, beta, x0, t0, sd.T, t_eval=resp.t, wave=WAVES)
    assert np.all(np.linalg.norm(resp.x - sol.y.T, axis=1) <= 1e-10 * np.linalg.norm(sol.y.T, axis=1))
    fins = fin_force_moment(resp.t, beta, params)
    force = sum(c.force_amplitude * np.sin(2 * np.pi * c.frequency * resp.t + c.force_phase) for c in WAVES)
    np.testing.assert_allclose(resp.force, fins[0] + force, rtol=1e-12, atol=1e-12)


def test_a_one_harmonic_sequence_is_the_single_wave_bit_for_bit() -> None:
    params, wave = BAUVParameters(), WAVES[0]
    one, single = sampled_data_model(params, 2, [wave]), sampled_data_model(params, 2, wave)
    for a, b in zip([one.Ad, one.Bd, one.du, one.Ew], [single.Ad, single.Bd, single.du, single.Ew], strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(one.node_maps, single.node_maps, strict=True):
        for u, v in zip(a, b, strict=True):
            np.testing.assert_array_equal(u, v)
    factors = perturbed_factors(3, seed=5)
    one, single = (bauv_batched.batched_node_maps(params, factors, 1, w) for w in ((wave,), wave))
    for name in ("Ad", "Bd", "du", "Ew"):
        np.testing.assert_array_equal(getattr(one, name), getattr(single, name), err_msg=name)


@pytest.mark.parametrize(
    ("wave", "error", "match"),
    [
        ([], ValueError, "empty sequence"),
        ((WAVES[0], {"frequency": 1.0}), TypeError, r"wave\[1\] must be a WaveDisturbance"),
        (np.array([1.0]), TypeError, "wave must be"),
    ],
)
def test_bad_wave_sequences_are_refused(wave, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        BAUVYawModel(wave=wave)
    with pytest.raises(error, match=match):
        sampled_data_model(BAUVParameters(), wave=wave)


def test_bd_equals_quadrature_of_4_5() -> None:
    """(4.5): Bd = int_0^T e^{As} B Phi(-s) f_v ds, by adaptive quadrature (independent path)."""
    params = BAUVParameters()
    sd = sampled_data_model(params)
    rhs0 = independent_rhs(params, 0.0)
    rhs1 = independent_rhs(params, 1.0)
    A = np.column_stack([rhs0(0.0, e) - rhs0(0.0, np.zeros(3)) for e in np.eye(3)])

    def integrand(s: float) -> np.ndarray:
        beta_part = rhs1(-s, np.zeros(3)) - rhs0(-s, np.zeros(3))  # B Phi(-s) f_v
        return scipy.linalg.expm(A * s) @ beta_part

    quad, _ = scipy.integrate.quad_vec(integrand, 0.0, sd.T, epsabs=1e-14, epsrel=1e-12)
    np.testing.assert_allclose(sd.Bd, quad, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(sd.Ad, scipy.linalg.expm(A * sd.T), rtol=1e-12)


def test_poles_match_thesis_to_four_decimals() -> None:
    for fin_offset in (0.01, 0.03944):
        poles = sampled_data_model(BAUVParameters(fin_offset=fin_offset)).poles
        assert np.allclose(poles.imag, 0.0)
        np.testing.assert_allclose(np.round(poles.real, 4), THESIS_POLES, atol=0)


def test_zeros_minimum_phase_at_small_offset_and_nonminimum_phase_at_ch6_offset() -> None:
    mp = sampled_data_model(BAUVParameters(fin_offset=0.01))
    nmp = sampled_data_model(BAUVParameters(fin_offset=0.03944))
    assert mp.is_minimum_phase and np.all(np.abs(mp.zeros) < 1)
    assert not nmp.is_minimum_phase
    assert np.sum(np.abs(nmp.zeros) > 1) == 1
    # The small zero matches the thesis's -0.4 at d_f = 0.03944 m within 0.01.
    assert np.min(np.abs(nmp.zeros.real + 0.4)) < 0.01


def test_gain_close_to_thesis_with_one_fin_and_doubles_with_two() -> None:
    one = sampled_data_model(BAUVParameters())
    two = sampled_data_model(BAUVParameters(n_fins=2))
    assert one.gain < 0
    assert abs(one.gain / -0.0096 - 1) < 0.06  # the documented ~5 % difference
    np.testing.assert_allclose(two.gain, 2 * one.gain, rtol=1e-12)
    np.testing.assert_allclose(two.du, 2 * one.du, rtol=1e-12)
    np.testing.assert_allclose(two.Ad, one.Ad, rtol=0, atol=0)


def test_transfer_function_matches_state_space() -> None:
    sd = sampled_data_model(BAUVParameters(fin_offset=0.03944))
    C = np.array([0.0, 0.0, 1.0])
    for z in (0.3 + 0.2j, -1.7, 2.5j, 1.1):
        direct = C @ np.linalg.solve(z * np.eye(3) - sd.Ad, sd.Bd)
        tf = np.polyval(sd.numerator, z) / np.polyval(sd.denominator, z)
        assert abs(direct - tf) <= 1e-10 * abs(direct)
    assert sd.gain == pytest.approx(C @ sd.Bd, rel=1e-12)


def test_fin_force_is_linear_in_beta() -> None:
    params = BAUVParameters(fin_offset=0.02, n_fins=2)
    t = np.linspace(0, 0.125, 11)
    f0, m0 = fin_force_moment(t, 0.0, params)
    f1, m1 = fin_force_moment(t, 1.0, params)
    f3, m3 = fin_force_moment(t, 0.3, params)
    np.testing.assert_allclose(f3, f0 + 0.3 * (f1 - f0), atol=1e-12)
    np.testing.assert_allclose(m3, m0 + 0.3 * (m1 - m0), atol=1e-12)
    # Cycle mean of the force is n_fins * (f_a0 + beta f_b0).
    tt = np.linspace(0, 0.125, 4001)[:-1]
    assert np.mean(fin_force_moment(tt, 0.3, params)[0]) == pytest.approx(2 * (0.0 + 0.3 * 68.9975), rel=1e-9)


def test_perturbation_scales_named_coefficients_only() -> None:
    base = BAUVParameters()
    pert = perturb_parameters(base, {"Y_v": 1.2, "f_b": 0.5})
    assert pert.Y_v == pytest.approx(1.2 * base.Y_v)
    np.testing.assert_allclose(pert.f_b, 0.5 * np.array(base.f_b))
    assert pert.N_r == base.N_r and pert.f_a == base.f_a and pert.m == base.m
    with pytest.raises(ValueError, match="valid"):
        perturb_parameters(base, {"Y_q": 1.1})
    with pytest.raises(ValueError, match="exactly one"):
        perturb_parameters(base)


def test_random_factors_within_bounds_and_reproducible() -> None:
    a = draw_plant_factors(0.5, np.random.default_rng(3))
    b = draw_plant_factors(0.5, np.random.default_rng(3))
    assert a == b and set(a) == set(PLANT_FACTOR_NAMES)
    assert all(0.5 <= v <= 1.5 for v in a.values())
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        draw_plant_factors(1.5, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"fin_frequency": 0.0}, "fin_frequency"),
        ({"fin_frequency": -8.0}, "fin_frequency"),
        ({"U": -0.7}, "U"),
        ({"n_fins": 0}, "n_fins"),
        ({"f_a": (1.0, 2.0)}, "same odd length"),
        ({"Y_v": float("nan")}, "finite"),
    ],
)
def test_invalid_parameters_raise(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BAUVParameters(**changes)


def test_unknown_parameter_field_lists_valid_ones() -> None:
    with pytest.raises(TypeError, match="valid"):
        BAUVParameters().replace(Yv=1.0)


def test_parameters_are_immutable() -> None:
    params = BAUVParameters()
    with pytest.raises(AttributeError):
        params.U = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("plant", ["bauv", "remus"])
def test_factor_draws_are_rng_uniform_bit_for_bit(plant: str) -> None:
    # The vector envs read the same uniforms from buffered per-row streams: the formula must be
    # rng.uniform's exactly, or a row would not reproduce the single env.
    draw, names = (
        (bauv_model.draw_plant_factors, bauv_model.PLANT_FACTOR_NAMES)
        if plant == "bauv"
        else (remus_model.draw_coefficient_factors, remus_model.HYDRODYNAMIC_COEFFICIENTS)
    )
    for seed in range(50):
        p = 0.02 * (seed % 40)
        factors = draw(p, np.random.default_rng(seed))
        expected = np.random.default_rng(seed).uniform(1.0 - p, 1.0 + p, size=len(names))
        assert list(factors) == list(names)
        np.testing.assert_array_equal(list(factors.values()), expected)
    with pytest.raises(ValueError, match=r"uncertainty must be in \[0, 1\)"):
        draw(1.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="one uniform per factor"):
        factors_from_uniforms(names, 0.1, np.zeros(len(names) - 1))


WAVE = WaveDisturbance(force_amplitude=2.0, moment_amplitude=0.3, frequency=1.3, force_phase=0.2, moment_phase=-0.5)


def perturbed_factors(m: int, seed: int = 0, p: float = 0.5) -> np.ndarray:
    return 1.0 + p * (2.0 * np.random.default_rng(seed).random((m, len(PLANT_FACTOR_NAMES))) - 1.0)


def expm_maps(params: BAUVParameters, factors: np.ndarray, cycles: int, wave) -> list[list[tuple]]:
    """Per plant, sampled_data_model's maps at the nodes j T / N, j = 1..N (the last is the sample)."""
    out = []
    for row in factors:
        sd = sampled_data_model(
            perturb_parameters(params, dict(zip(PLANT_FACTOR_NAMES, row, strict=True))), cycles, wave
        )
        out.append([*sd.node_maps, (sd.Ad, sd.Bd, sd.du, sd.Ew)])
    return out


def map_pairs(maps, params: BAUVParameters, factors: np.ndarray, cycles: int, wave):
    """``(batched, expm, (plant, node))`` for every map of every plant and node."""
    for i, reference in enumerate(expm_maps(params, factors, cycles, wave)):
        for j, node in enumerate(reference):
            for got, want in zip((maps.Ad[i, j], maps.Bd[i, j], maps.du[i, j], maps.Ew[i, j]), node, strict=True):
                yield got, want, (i, j)


@pytest.mark.parametrize("cycles", [1, 3])
@pytest.mark.parametrize("wave", [None, WAVE, WAVES])
def test_batched_node_maps_equal_the_matrix_exponential(cycles: int, wave) -> None:
    params, factors = BAUVParameters(), perturbed_factors(12, seed=cycles)
    maps = bauv_batched.batched_node_maps(params, factors, cycles, wave)
    n_wave = 2 * len(wave) if isinstance(wave, tuple) else 2
    assert maps.Ad.shape == (12, 5 * cycles, 3, 3) and maps.Ew.shape == (12, 5 * cycles, 3, n_wave)
    assert maps.fallback_rows == ()
    for got, want, where in map_pairs(maps, params, factors, cycles, wave):
        assert np.abs(got - want).max() <= 1e-12 * max(np.abs(want).max(), 1e-300), where


def test_batched_node_maps_are_exact_for_long_intervals_and_stiff_plants() -> None:
    """The series' other paths: 20 fin cycles per decision (100 nodes: the series covers ~20 of
    them, then composes) and a plant 3000x as damped (h ||a|| ~ 34: the node step halved 6 times
    and doubled back), against the matrix exponential. The tolerance is the one the cancellation
    in du at the last node allows (~1e-12 of the map's largest entry, as for the expm-free
    harmonic sum before the closed form)."""
    params, names = BAUVParameters(), list(PLANT_FACTOR_NAMES)
    factors = np.vstack([perturbed_factors(2, seed=21), np.ones(12)])
    factors[2, names.index("Y_v")] = factors[2, names.index("N_r")] = 3000.0
    for cycles in (1, 20):
        maps = bauv_batched.batched_node_maps(params, factors, cycles)
        assert maps.fallback_rows == ()
        for got, want, where in map_pairs(maps, params, factors, cycles, None):
            assert np.abs(got - want).max() <= 2e-12 * np.abs(want).max(), (cycles, where)


@pytest.mark.parametrize(("wave", "rtol"), [(WAVE, 1e-8), (WAVES, 1e-10)])
def test_batched_node_maps_match_solve_ivp_at_the_nodes(wave, rtol: float) -> None:
    """Independent check: the states at the position nodes of a perturbed plant with a wave (sum)."""
    params, factors = BAUVParameters(), perturbed_factors(1, seed=7)
    true = perturb_parameters(params, dict(zip(PLANT_FACTOR_NAMES, factors[0], strict=True)))
    maps = bauv_batched.batched_node_maps(params, factors, 1, wave)
    T, x0, beta, t0 = 1 / 8, np.array([0.02, -0.01, 0.3]), 0.25, 3 / 8
    tau = np.arange(1, 6) * T / 5
    sol = reference_solution(true, beta, x0, t0, T, t_eval=t0 + tau, wave=wave)
    s0 = oscillator(wave if isinstance(wave, tuple) else (wave,), t0)
    for j in range(5):
        x = maps.Ad[0, j] @ x0 + maps.Bd[0, j] * beta + maps.du[0, j] + maps.Ew[0, j] @ s0
        assert np.linalg.norm(x - sol.y[:, j]) <= rtol * np.linalg.norm(sol.y[:, j]), j


@pytest.mark.parametrize("wave", [WAVE, WAVES])
def test_batched_node_maps_fall_back_to_expm_near_resonance(monkeypatch: pytest.MonkeyPatch, wave) -> None:
    params, factors = BAUVParameters(), perturbed_factors(3, seed=3)
    monkeypatch.setattr(bauv_batched, "SYLVESTER_SEPARATION", np.inf)  # every plant counts as resonant
    maps = bauv_batched.batched_node_maps(params, factors, 1, wave)
    assert maps.fallback_rows == (0, 1, 2)
    for got, want, where in map_pairs(maps, params, factors, 1, wave):
        np.testing.assert_array_equal(got, want, err_msg=str(where))


@pytest.mark.parametrize("factors", [np.ones(12), np.ones((2, 11)), np.full((2, 12), np.nan)])
def test_batched_node_maps_reject_bad_factors(factors: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"shape \(m, 12\)"):
        bauv_batched.batched_node_maps(BAUVParameters(), factors)


def test_perturbed_parameter_arrays_are_perturb_parameters_bit_for_bit() -> None:
    params, factors = BAUVParameters(), perturbed_factors(5, seed=11)
    arrays = bauv_batched.perturbed_parameter_arrays(params, factors)
    for i, row in enumerate(factors):
        perturbed = perturb_parameters(params, dict(zip(PLANT_FACTOR_NAMES, row, strict=True)))
        for name in PLANT_FACTOR_NAMES:
            np.testing.assert_array_equal(arrays[name][i], np.asarray(getattr(perturbed, name)), err_msg=name)
