"""Exact sampled-data maps of many perturbed BAUV plants at once (the vector env's new true plants).

:func:`batched_node_maps` gives, for ``m`` factor rows, the maps of (4.6) at the quadrature
nodes of one decision interval, the same as :func:`auv_envs.models.bauv.sampled_data_model`
per plant (to ~1e-14 relative) without a 23x23 matrix exponential per plant: Sylvester solves
per exosystem rotation block and a batched Taylor ``expm`` of the small plant block, with the
matrix exponential as the fallback near resonance. Pure numpy/scipy (no gymnasium).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auv_envs.models.bauv import (
    FIN_VECTORS,
    HYDRODYNAMIC_COEFFICIENTS,
    PLANT_FACTOR_NAMES,
    POSITION_NODES_PER_CYCLE,
    BAUVParameters,
    Wave,
    net_fin_load,
    perturb_parameters,
    sampled_data_model,
    wave_harmonics,
)

__all__ = ["SYLVESTER_SEPARATION", "BatchedNodeMaps", "batched_node_maps", "perturbed_parameter_arrays"]


@dataclass(frozen=True)
class BatchedNodeMaps:
    """Sampled-data maps of ``m`` perturbed plants at the nodes ``tau_j = j T / N``, j = 1..N.

    ``x(kT + tau_j) = Ad[i, j-1] x[k] + Bd[i, j-1] beta_k + du[i, j-1] (+ Ew[i, j-1] s_k)`` for
    plant ``i``; node N is the next sample (``Ad[:, -1]`` is ``Ad`` of (4.6)), the others are the
    position nodes of :attr:`SampledDataModel.node_maps`. ``fallback_rows`` lists the plants
    that were computed with :func:`sampled_data_model` instead (see :func:`batched_node_maps`).
    """

    Ad: np.ndarray  # (m, N, 3, 3)
    Bd: np.ndarray  # (m, N, 3)
    du: np.ndarray  # (m, N, 3)
    Ew: np.ndarray  # (m, N, 3, 2K) for K wave harmonics, (m, N, 3, 2) zeros without a wave
    fallback_rows: tuple[int, ...] = ()


#: :func:`batched_node_maps` falls back to the matrix exponential for a plant when an eigenvalue
#: of its A comes this close (relative to the block's scale) to an exosystem eigenvalue +-i w.
SYLVESTER_SEPARATION = 1e-6


def perturbed_parameter_arrays(params: BAUVParameters, factors: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`perturb_parameters` for ``m`` factor rows at once: ``{name: factor * nominal}`` for
    every name of :data:`PLANT_FACTOR_NAMES`, shape ``(m,)`` (coefficients) or ``(m, 2N+1)``
    (fin vectors); the same values bit for bit. ``factors`` has shape ``(m, 12)``, columns in
    :data:`PLANT_FACTOR_NAMES` order."""
    factors = np.asarray(factors, dtype=float)
    if factors.ndim != 2 or factors.shape[1] != len(PLANT_FACTOR_NAMES) or not np.isfinite(factors).all():
        raise ValueError(
            f"factors must be a finite array of shape (m, {len(PLANT_FACTOR_NAMES)}) "
            f"(columns {list(PLANT_FACTOR_NAMES)}), got shape {factors.shape}"
        )
    out = {}
    for name, column in zip(PLANT_FACTOR_NAMES, factors.T, strict=True):
        nominal = getattr(params, name)
        out[name] = column[:, None] * np.asarray(nominal) if name in FIN_VECTORS else column * nominal
    return out


def batched_node_maps(
    params: BAUVParameters,
    factors: np.ndarray,
    cycles_per_decision: int = 1,
    wave: Wave | None = None,
) -> BatchedNodeMaps:
    """The maps of :func:`sampled_data_model` (samples and position nodes) for ``m`` perturbed
    copies of ``params`` at once: row ``i`` of ``factors`` (shape ``(m, 12)``, columns in
    :data:`PLANT_FACTOR_NAMES` order) gives ``perturb_parameters(params, dict(zip(names, row)))``.

    The same exact discretization, by the structure of the augmented generator instead of one
    23x23 ``expm`` per plant: its exosystem is a constant plus rotation blocks ``R_b`` (fin
    harmonics ``k w``, each wave harmonic's ``w_w``), so the response to block ``b`` is
    ``Y_b e^{R_b tau} - e^{A tau} Y_b`` with ``A Y_b - Y_b R_b = -F_b`` (a Sylvester equation,
    which the structure of ``A`` reduces to a 2x2 complex solve, for all plants and blocks at
    once), and the constant input's is ``int_0^tau e^{A s} ds g_0`` (from a batched 5x5 Taylor
    ``expm`` over one node step, raised to the node powers). Agrees with :func:`sampled_data_model`
    to ~1e-14 relative (``tests/test_bauv_model.py``). Where an eigenvalue of ``A`` is within
    :data:`SYLVESTER_SEPARATION` of ``+-i w_b`` (a resonance the BAUV's slow, real modes never
    reach) the Sylvester solve would lose accuracy: that plant is computed by
    :func:`sampled_data_model` and listed in ``fallback_rows``.
    """
    perturbed = perturbed_parameter_arrays(params, factors)
    if int(cycles_per_decision) != cycles_per_decision or cycles_per_decision < 1:
        raise ValueError(f"cycles_per_decision must be a positive integer, got {cycles_per_decision!r}")
    factors = np.asarray(factors, dtype=float)
    m, p = len(factors), params
    Y_rdot, Y_vdot, Y_r, Y_v, N_rdot, N_vdot, N_r, N_v = (perturbed[k] for k in HYDRODYNAMIC_COEFFICIENTS)
    f_a, f_b, m_a, m_b = (perturbed[k] for k in FIN_VECTORS)
    # continuous_matrices and fin_input_matrices (2.8)-(2.10), per plant.
    mass = np.empty((m, 2, 2))
    mass[:, 0, 0], mass[:, 0, 1] = p.m - Y_vdot, p.m * p.X_G - Y_rdot
    mass[:, 1, 0], mass[:, 1, 1] = p.m * p.X_G - N_vdot, p.Iz - N_rdot
    damping = np.empty((m, 2, 2))
    damping[:, 0, 0], damping[:, 0, 1] = Y_v * p.U, Y_r * p.U - p.m * p.U
    damping[:, 1, 0], damping[:, 1, 1] = N_v * p.U, N_r * p.U - p.m * p.X_G * p.U
    # The 2x2 inverse by its formula (np.linalg on a stack of 2x2 matrices costs ~2 us each).
    det = mass[:, 0, 0] * mass[:, 1, 1] - mass[:, 0, 1] * mass[:, 1, 0]
    mass_inv = np.empty((m, 2, 2))
    mass_inv[:, 0, 0], mass_inv[:, 0, 1] = mass[:, 1, 1], -mass[:, 0, 1]
    mass_inv[:, 1, 0], mass_inv[:, 1, 1] = -mass[:, 1, 0], mass[:, 0, 0]
    mass_inv /= det[:, None, None]
    A = np.zeros((m, 3, 3))
    A[:, :2, :2] = mass_inv @ damping
    A[:, 2, 1] = 1.0
    B_v = np.zeros((m, 3, 2))
    B_v[:, :2, :] = mass_inv
    G_c = B_v @ np.stack(net_fin_load(f_a, m_a, p.fin_offset, p.n_fins), axis=1)  # (m, 3, 2 N_h + 1)
    G_v = B_v @ np.stack(net_fin_load(f_b, m_b, p.fin_offset, p.n_fins), axis=1)

    cycles = int(cycles_per_decision)
    T = cycles / p.fin_frequency
    N = POSITION_NODES_PER_CYCLE * cycles
    tau = np.arange(1, N + 1) * (T / N)
    # Constant input: the 5x5 generator [[A, g_c, g_v], [0, 0, 0]] over one node step, then powers.
    Z5 = np.zeros((m, 5, 5))
    Z5[:, :3, :3], Z5[:, :3, 3], Z5[:, :3, 4] = A, G_c[:, :, 0], G_v[:, :, 0]
    E = _batched_expm(Z5 * (T / N))
    powers = [E]
    for _ in range(N - 1):
        powers.append(powers[-1] @ E)
    P = np.stack(powers, axis=1)  # (m, N, 5, 5)
    Ad = P[:, :, :3, :3].copy()
    du, Bd = P[:, :, :3, 3].copy(), P[:, :, :3, 4].copy()

    # Rotation blocks R_b = [[0, w_b], [-w_b, 0]] on (sin, cos): with y = y_sin + i y_cos and
    # f = f_sin + i f_cos the Sylvester equation A Y - Y R_b = -F_b is (A - i w_b I) y = -f.
    # A = [[a, 0], [(0, 1), 0]] (psidot = r) makes that a 2x2 complex solve and one division.
    w = 2.0 * np.pi * p.fin_frequency
    n_h = p.n_harmonics
    components = wave_harmonics(wave)  # one rotation block each (superposition)
    omegas = np.array([k * w for k in range(1, n_h + 1)] + [2.0 * np.pi * c.frequency for c in components])
    f = np.zeros((m, len(omegas), 3, 2), dtype=complex)  # per block and input (fin c, fin v; wave)
    f[:, :n_h, :, 0] = (G_c[:, :, 1::2] + 1j * G_c[:, :, 2::2]).transpose(0, 2, 1)
    f[:, :n_h, :, 1] = (G_v[:, :, 1::2] + 1j * G_v[:, :, 2::2]).transpose(0, 2, 1)
    for j, component in enumerate(components):
        F_w = B_v @ component.input_matrix()  # (m, 3, 2): the harmonic's (sin, cos) columns
        f[:, n_h + j, :, 0] = F_w[:, :, 0] + 1j * F_w[:, :, 1]
    iw = (1j * omegas)[None, :, None]  # (1, blocks, 1)
    a00, a01, a10, a11 = (A[:, i, j][:, None, None] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    r0, r1, r2 = -f[:, :, 0], -f[:, :, 1], -f[:, :, 2]
    det_w = (a00 - iw) * (a11 - iw) - a01 * a10
    y = np.empty_like(f)
    y[:, :, 0] = ((a11 - iw) * r0 - a01 * r1) / det_w
    y[:, :, 1] = ((a00 - iw) * r1 - a10 * r0) / det_w
    y[:, :, 2] = (y[:, :, 1] - r2) / iw
    Y = np.concatenate((y.real, y.imag), axis=2)  # (m, blocks, 6, 2): (y_sin; y_cos) per block and input
    # Harmonic k at phi(0) = (sin 0, cos 0) = (0, 1): Y (sin k w tau, cos k w tau) - e^{A tau} y_cos.
    wt = np.multiply.outer(tau, omegas[:n_h])  # (N, N_h)
    sin_wt, cos_wt = np.sin(wt), np.cos(wt)
    y_sin, y_cos = Y[:, :n_h, :3], Y[:, :n_h, 3:]  # (m, N_h, 3, 2)
    periodic = (sin_wt @ y_sin.reshape(m, n_h, 6) + cos_wt @ y_cos.reshape(m, n_h, 6)).reshape(m, N, 3, 2)
    start = y_cos.sum(axis=1)  # (m, 3, 2): the particular solution at tau = 0
    forced = periodic - Ad @ start[:, None]  # (m, N, 3, 2)
    du += forced[..., 0]
    Bd += forced[..., 1]
    Ew = np.zeros((m, N, 3, 2))
    columns = []
    for b in range(n_h, len(omegas)):  # X_w(tau) = Y_w e^{R tau} - e^{A tau} Y_w, e^{R tau} = [[c, s], [-s, c]]
        Y_w = np.stack((Y[:, b, :3, 0], Y[:, b, 3:, 0]), axis=-1)  # (m, 3, 2)
        ct, st = np.cos(omegas[b] * tau), np.sin(omegas[b] * tau)
        rotation = np.stack((np.stack((ct, st), -1), np.stack((-st, ct), -1)), -2)  # (N, 2, 2)
        columns.append(Y_w[:, None] @ rotation - Ad @ Y_w[:, None])
    if columns:
        Ew = columns[0] if len(columns) == 1 else np.concatenate(columns, axis=-1)

    # Plants too close to a resonance: the matrix exponential instead (see the docstring). The
    # eigenvalues of A are 0 (psi) and those of its (v, r) block, from the 2x2 formula.
    half_trace = 0.5 * (A[:, 0, 0] + A[:, 1, 1])
    root = np.sqrt((half_trace**2 - (A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0])).astype(complex))
    eig = np.stack((half_trace + root, half_trace - root, np.zeros(m)), axis=1)  # (m, 3)
    scale = np.abs(eig).max(axis=1)[:, None] + omegas[None]
    gap = np.min(np.abs(np.abs(eig.imag)[:, :, None] - omegas) + np.abs(eig.real)[:, :, None], axis=1)
    fallback = np.flatnonzero((gap < SYLVESTER_SEPARATION * scale).any(axis=1) | ~np.isfinite(Y).all(axis=(1, 2, 3)))
    for i in fallback.tolist():
        sd = sampled_data_model(
            perturb_parameters(p, dict(zip(PLANT_FACTOR_NAMES, factors[i], strict=True))), cycles, wave
        )
        for j, (Aj, Bj, dj, Ej) in enumerate([*sd.node_maps, (sd.Ad, sd.Bd, sd.du, sd.Ew)]):
            Ad[i, j], Bd[i, j], du[i, j], Ew[i, j] = Aj, Bj, dj, Ej
    return BatchedNodeMaps(Ad, Bd, du, Ew, tuple(fallback.tolist()))


def _batched_expm(X: np.ndarray) -> np.ndarray:
    """``expm`` of a stack of small matrices ``(m, n, n)``: scaling and squaring of a Taylor
    polynomial whose degree keeps the truncation below 2^-56 relative (1-norm scaled to <= 1/4:
    at most degree 12; the BAUV's node step has norm ~0.1: degree 10, no squaring).
    ``scipy.linalg.expm`` loops over a stack in Python (~23 us per 5x5 matrix); this is a few
    batched products for all of them."""
    norm = float(np.abs(X).sum(axis=-2).max()) if X.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    Xs = X / 2.0**squarings
    theta, degree = norm / 2.0**squarings, 1
    while theta ** (degree + 1) / math.factorial(degree + 1) > 2.0**-56:
        degree += 1
    eye = np.eye(X.shape[-1])
    E = eye + Xs / degree
    for k in range(degree - 1, 0, -1):  # Horner: I + X/k (I + X/(k+1) (...))
        E = eye + (Xs @ E) / k
    for _ in range(squarings):
        E = E @ E
    return E
