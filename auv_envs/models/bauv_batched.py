"""Exact sampled-data maps of many perturbed BAUV plants at once (the vector env's new true plants).

:func:`batched_node_maps` gives, for ``m`` factor rows, the maps of (4.6) at the quadrature
nodes of one decision interval, the same as :func:`auv_envs.models.bauv.sampled_data_model`
per plant (to ~1e-13 of each map's largest entry) without a 23x23 matrix exponential per
plant: closed formulas on arrays of plants (plant last), the functions of the 2x2 plant block
as ``alpha I + beta a`` (Cayley-Hamilton) and one 2x2 complex solve per exosystem rotation
block, with the matrix exponential as the fallback near resonance. Pure numpy/scipy (no
gymnasium).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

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

    The data is one plant-last array ``columns`` (N, 3, 5 + 2K, m): per node and state row, the
    columns of ``(Ad, Bd, du, Ew)`` (K wave harmonics; K = 1, zeros, without a wave), the layout
    the vector env installs without a transpose; ``Ad``, ``Bd``, ``du`` and ``Ew`` are views of it.
    """

    columns: np.ndarray  # (N, 3, 5 + 2K, m)
    fallback_rows: tuple[int, ...] = ()

    @property
    def Ad(self) -> np.ndarray:  # (m, N, 3, 3)
        return self.columns[:, :, :3].transpose(3, 0, 1, 2)

    @property
    def Bd(self) -> np.ndarray:  # (m, N, 3)
        return self.columns[:, :, 3].transpose(2, 0, 1)

    @property
    def du(self) -> np.ndarray:  # (m, N, 3)
        return self.columns[:, :, 4].transpose(2, 0, 1)

    @property
    def Ew(self) -> np.ndarray:  # (m, N, 3, 2K)
        return self.columns[:, :, 5:].transpose(3, 0, 1, 2)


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
    23x23 ``expm`` per plant, in closed formulas on arrays of plants (every 2x2 operation one
    NumPy call for all plants). The plant block ``a`` (the (v, r) rows of (2.8)) is 2x2, so every
    function of it is ``alpha I + beta a`` (Cayley-Hamilton, ``a^2 = tr(a) a - det(a) I``): the
    constant input's response needs ``F_0 = e^{a tau}``, ``F_1 = int_0^tau e^{a s} ds`` and
    ``F_2 = int_0^tau F_1`` (psi integrates r), from their Taylor series at the nodes
    (:func:`_node_functions`, truncated below 2^-56). The exosystem's rotation blocks ``R_b``
    (fin harmonics ``k w``, each wave harmonic's ``w_w``) give ``Y_b e^{R_b tau} - e^{A tau} Y_b``
    with ``A Y_b - Y_b R_b = -F_b`` (a Sylvester equation: one 2x2 complex solve). Agrees with
    :func:`sampled_data_model` to ~1e-13 of each map's largest entry (``tests/test_bauv_model.py``).
    Where an eigenvalue of ``A`` is within :data:`SYLVESTER_SEPARATION` of ``+-i w_b`` (a resonance the
    BAUV's slow, real modes never reach) the Sylvester solve would lose accuracy: that plant is
    computed by :func:`sampled_data_model` and listed in ``fallback_rows``.
    """
    perturbed = perturbed_parameter_arrays(params, factors)
    if int(cycles_per_decision) != cycles_per_decision or cycles_per_decision < 1:
        raise ValueError(f"cycles_per_decision must be a positive integer, got {cycles_per_decision!r}")
    factors = np.asarray(factors, dtype=float)
    m, p, U = len(factors), params, params.U
    Y_rdot, Y_vdot, Y_r, Y_v, N_rdot, N_vdot, N_r, N_v = (perturbed[k] for k in HYDRODYNAMIC_COEFFICIENTS)
    # continuous_matrices (2.8)-(2.9) on (2, 2, m) arrays: the mass matrix's inverse (B_v's rows
    # v, r) and a = mass^-1 damping, the (v, r) block of A.
    mass = np.array([[p.m - Y_vdot, p.m * p.X_G - Y_rdot], [p.m * p.X_G - N_vdot, p.Iz - N_rdot]])
    damping = np.array([[Y_v * U, Y_r * U - p.m * U], [N_v * U, N_r * U - p.m * p.X_G * U]])
    det = mass[0, 0] * mass[1, 1] - mass[0, 1] * mass[1, 0]
    inv = np.array([[mass[1, 1], -mass[0, 1]], [-mass[1, 0], mass[0, 0]]]) / det
    a = inv[:, 0:1] * damping[0] + inv[:, 1:2] * damping[1]
    a00, a01, a10, a11 = a[0, 0], a[0, 1], a[1, 0], a[1, 1]
    tr, dt = a00 + a11, a00 * a11 - a01 * a10
    # The fins' net force and moment (2.5) per input (fin c: phi, fin v: beta phi): the constant
    # terms (2, m) and the harmonics k = 1..N_h as complex amplitudes sin + i cos, (2, N_h, m).
    n_h = p.n_harmonics
    constant = {k: perturbed[k][:, 0] for k in FIN_VECTORS}
    harmonic = {k: (perturbed[k][:, 1::2] + 1j * perturbed[k][:, 2::2]).T for k in FIN_VECTORS}
    load_0 = [
        net_fin_load(constant[f], constant[mo], p.fin_offset, p.n_fins) for f, mo in (("f_a", "m_a"), ("f_b", "m_b"))
    ]
    load_k = [
        net_fin_load(harmonic[f], harmonic[mo], p.fin_offset, p.n_fins) for f, mo in (("f_a", "m_a"), ("f_b", "m_b"))
    ]

    cycles = int(cycles_per_decision)
    T = cycles / p.fin_frequency
    N = POSITION_NODES_PER_CYCLE * cycles
    h = T / N
    tau = np.arange(1, N + 1) * h
    alpha, beta = _node_functions(tr, dt, np.abs(a).sum(axis=0).max(axis=0), h, N)  # (N, 3, m) each
    components = wave_harmonics(wave)  # one rotation block each (superposition)
    columns = np.zeros((N, 3, 5 + 2 * max(1, len(components)), m))
    # Ad: F_0 = alpha_0 I + beta_0 a on (v, r); psi = psi_0 + int r, the r row of F_1.
    Ad = columns[:, :, :3]
    np.multiply(beta[:, 0, None, None], a, out=Ad[:, :2, :2])
    Ad[:, 0, 0] += alpha[:, 0]
    Ad[:, 1, 1] += alpha[:, 0]
    np.multiply(beta[:, 1], a10, out=Ad[:, 2, 0])
    np.multiply(beta[:, 1], a11, out=Ad[:, 2, 1])
    Ad[:, 2, 1] += alpha[:, 1]
    Ad[:, 2, 2] = 1.0

    def propagate(x: np.ndarray) -> np.ndarray:
        """``e^{A tau_j} x`` for vectors ``x`` (3, k, m): (N, 3, k, m)."""
        out = Ad[:, :, 0, None] * x[0]
        out += Ad[:, :, 1, None] * x[1]
        out[:, 2] += x[2]
        return out

    # Rotation blocks R_b = [[0, w_b], [-w_b, 0]] on (sin, cos): with y = y_sin + i y_cos and the
    # load L = L_sin + i L_cos the Sylvester equation A Y - Y R_b = -B_v L_b is (A - i w_b I) y =
    # -B_v L: on (v, r) (damping - i w_b mass) y = -L, a 2x2 complex solve, and psi = r / (i w_b).
    w = 2.0 * np.pi * p.fin_frequency
    omegas = np.array([k * w for k in range(1, n_h + 1)] + [2.0 * np.pi * c.frequency for c in components])
    iw = (1j * omegas)[:, None]
    K = damping[:, :, None] - iw * mass[:, :, None]  # (2, 2, blocks, m)
    det_K = K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]

    def solve(force: np.ndarray, moment: np.ndarray, b: slice) -> np.ndarray:
        """``y`` (blocks, 3, ..., m) for complex loads ``force``, ``moment`` (blocks, ..., m) of blocks ``b``."""
        shape = (-1,) + (1,) * (force.ndim - 2) + (m,)
        k00, k01, k10, k11 = (x[b].reshape(shape) for x in (K[0, 0], K[0, 1], K[1, 0], K[1, 1]))
        inverse = (1.0 / det_K[b]).reshape(shape)
        y = np.empty((force.shape[0], 3) + force.shape[1:], dtype=complex)
        v = k01 * moment
        v -= k11 * force
        np.multiply(v, inverse, out=y[:, 0])
        r = k10 * force
        r -= k00 * moment
        np.multiply(r, inverse, out=y[:, 1])
        np.multiply(r, (1.0 / iw[b]).reshape(shape[:-1] + (1,)) * inverse, out=y[:, 2])
        return y

    # The fin terms: the constant input's response F_1 B_v L_0 (psi: the r row of F_2) plus each
    # harmonic's Y (sin k w tau, cos k w tau) - e^{A tau} y_cos (phi(0) = (sin 0, cos 0) = (0, 1));
    # inputs on the axis before the plants (fin c, fin v).
    g = np.array([[inv[x, 0] * F + inv[x, 1] * M for F, M in load_0] for x in range(2)])  # (2, 2, m)
    ag = a[:, 0, None] * g[0] + a[:, 1, None] * g[1]  # a g, (2, 2, m)
    forced = np.empty((N, 3, 2, m))
    forced[:, :2] = alpha[:, 1, None, None] * g + beta[:, 1, None, None] * ag
    forced[:, 2] = alpha[:, 2, None] * g[1] + beta[:, 2, None] * ag[1]
    y_fin = solve(*(np.stack([load[i] for load in load_k], axis=1) for i in range(2)), slice(0, n_h))  # (N_h, 3, 2, m)
    # sum_k y_sin sin + y_cos cos = Im(sum_k y_k e^{i k w tau}): one complex product.
    rotation = np.exp(1j * np.multiply.outer(tau, omegas[:n_h]))  # (N, N_h)
    forced += (rotation @ y_fin.reshape(n_h, -1)).imag.reshape(N, 3, 2, m)
    forced -= propagate(y_fin.imag.sum(axis=0))
    columns[:, :, 3] = forced[:, :, 1]  # Bd (input beta phi), du (input phi)
    columns[:, :, 4] = forced[:, :, 0]
    # Each wave harmonic: X_w(tau) = Y_w e^{R tau} - e^{A tau} Y_w, e^{R tau} = [[c, s], [-s, c]].
    for j, component in enumerate(components):
        W = component.input_matrix()  # (F_w, M_w) from the harmonic's (sin, cos): the same for every plant
        b = slice(n_h + j, n_h + j + 1)
        y_w = solve(np.full((1, m), W[0, 0] + 1j * W[0, 1]), np.full((1, m), W[1, 0] + 1j * W[1, 1]), b)[0]
        ys, yc = y_w.real, y_w.imag  # (3, m)
        ct, st = (fn(omegas[n_h + j] * tau)[:, None, None] for fn in (np.cos, np.sin))
        rotated = np.stack((ys * ct - yc * st, ys * st + yc * ct), axis=2)  # (N, 3, 2, m)
        columns[:, :, 5 + 2 * j : 7 + 2 * j] = rotated - propagate(np.stack((ys, yc), axis=1))

    # Plants too close to a resonance: the matrix exponential instead (see the docstring). The
    # eigenvalues of A are 0 (psi) and those of its (v, r) block, from the 2x2 formula.
    # Real eigenvalues (the BAUV's) are within the separation only if larger than ~1e6 w_1: the
    # full test is for plants with complex ones (and non-finite maps, e.g. a singular mass matrix).
    half_trace = 0.5 * tr
    discriminant = half_trace**2 - dt
    largest = np.abs(half_trace) + np.sqrt(np.abs(discriminant))  # |eigenvalue| bound, exact if real
    bad = ~np.isfinite(columns.sum(axis=(0, 1, 2))) | (
        largest * SYLVESTER_SEPARATION > omegas.min() * (1.0 - SYLVESTER_SEPARATION)
    )
    complex_rows = np.flatnonzero(discriminant < 0.0)
    if complex_rows.size:
        root = np.sqrt(discriminant[complex_rows].astype(complex))
        ht = half_trace[complex_rows]
        eig = np.stack((ht + root, ht - root, np.zeros(len(complex_rows))))  # (3, rows)
        scale = np.abs(eig).max(axis=0)[:, None] + omegas  # (rows, blocks)
        gap = np.min(np.abs(np.abs(eig.imag)[:, :, None] - omegas) + np.abs(eig.real)[:, :, None], axis=0)
        bad[complex_rows] |= (gap < SYLVESTER_SEPARATION * scale).any(axis=1)
    fallback = np.flatnonzero(bad)
    for i in fallback.tolist():
        sd = sampled_data_model(
            perturb_parameters(p, dict(zip(PLANT_FACTOR_NAMES, factors[i], strict=True))), cycles, wave
        )
        for j, (Aj, Bj, dj, Ej) in enumerate([*sd.node_maps, (sd.Ad, sd.Bd, sd.du, sd.Ew)]):
            columns[j, :, :3, i], columns[j, :, 3, i], columns[j, :, 4, i], columns[j, :, 5:, i] = Aj, Bj, dj, Ej
    return BatchedNodeMaps(columns, tuple(fallback.tolist()))


def _node_functions(tr: np.ndarray, det: np.ndarray, norm: np.ndarray, h: float, n_nodes: int) -> np.ndarray:
    """``F_k(j h) = alpha I + beta a``, k = 0, 1, 2, at the nodes j = 1..n_nodes: (2, n_nodes, 3, m),
    alpha then beta, for 2x2 blocks ``a`` of trace ``tr``, determinant ``det`` and 1-norm ``norm``
    (arrays of plants).

    ``F_0(s) = e^{a s}``, ``F_1(s) = int_0^s F_0``, ``F_2(s) = int_0^s F_1`` are the Taylor series
    ``sum_j a^j s^{j+k} / (j+k)!`` with ``a^j = p_j I + q_j a`` (``p_{j+1} = -det q_j``,
    ``q_{j+1} = p_j + tr q_j``): one product of the coefficients ``s^n / n!`` of the first L nodes
    (``L h ||a|| <= 1``) with the ``(p_j, q_j)`` of all plants, truncated where
    ``theta^{D+1} / (D+1)!`` is below 2^-56. Later nodes compose: ``e^{Z (s+u)} = e^{Z s} e^{Z u}``
    for the generator ``Z = [[a, I, 0], [0, 0, I], [0, 0, 0]]`` gives ``F_0(s+u) = F_0(s) F_0(u)``,
    ``F_1(s+u) = F_0(s) F_1(u) + F_1(s)`` and ``F_2(s+u) = F_0(s) F_2(u) + u F_1(s) + F_2(s)``;
    a node step with ``h ||a|| > 1`` (not a BAUV plant: ~0.05) is halved and doubled back.
    """
    finite = norm[np.isfinite(norm)]
    theta = h * float(finite.max()) if finite.size else 0.0
    halvings = max(0, math.ceil(math.log2(theta))) if theta > 1.0 else 0
    step = h / 2.0**halvings
    span = 1 if halvings else max(1, min(n_nodes, int(1.0 / theta) if theta > 0.0 else n_nodes))
    theta_span = span * theta / 2.0**halvings
    degree = 1
    while theta_span ** (degree + 1) / math.factorial(degree + 1) > 2.0**-56:
        degree += 1
    m = len(tr)
    powers = np.empty((degree + 1, 2, m))  # (p_j, q_j)
    powers[0, 0], powers[0, 1] = 1.0, 0.0  # a^0 = I
    powers[1, 0], powers[1, 1] = 0.0, 1.0  # a^1 = a (degree >= 1)
    for j in range(1, degree):
        np.multiply(powers[j, 1], -det, out=powers[j + 1, 0])
        np.multiply(powers[j, 1], tr, out=powers[j + 1, 1])
        powers[j + 1, 1] += powers[j, 0]
    taylor = _taylor_coefficients(step, span, degree)
    F = (taylor @ powers.reshape(degree + 1, 2 * m)).reshape(span, 3, 2, m)
    F = np.ascontiguousarray(F.transpose(2, 0, 1, 3))  # (2, span, 3, m)

    def compose(x: np.ndarray, y: np.ndarray, u: np.ndarray | float) -> np.ndarray:
        """``F(s + u)`` from ``x = F(s)`` (2, 3, m) and ``y = F(u)`` (2, L, 3, m), ``u`` (L, 1) or a float."""
        (a0, b0), (c, d) = x[:, 0], y  # F_0(s) times each F_k(u): (alpha I + beta a)(gamma I + delta a)
        bd = b0 * d
        out = np.empty_like(y)
        out[0] = a0 * c - det * bd
        out[1] = a0 * d + b0 * c + tr * bd
        out[:, :, 1] += x[:, 1, None]
        out[:, :, 2] += u * x[:, 1, None] + x[:, 2, None]
        return out

    for _ in range(halvings):
        F = compose(F[:, 0], F, step)
        step *= 2.0
    blocks, done = [F], span
    u = (h * np.arange(1, span + 1))[:, None]
    while done < n_nodes:
        blocks.append(compose(blocks[-1][:, -1], F, u))
        done += span
    return np.concatenate(blocks, axis=1)[:, :n_nodes] if len(blocks) > 1 else F


@lru_cache(maxsize=16)
def _taylor_coefficients(step: float, span: int, degree: int) -> np.ndarray:
    """``(j s)^(n+k) / (n+k)!`` for the nodes j = 1..span, k = 0, 1, 2 (rows j, k) and n = 0..degree (columns)."""
    n = np.arange(degree + 3)
    factorials = np.array([float(math.factorial(i)) for i in n])
    s = step * np.arange(1, span + 1)
    out = np.array([[t ** n[k : k + degree + 1] / factorials[k : k + degree + 1] for k in range(3)] for t in s])
    out = out.reshape(3 * span, degree + 1)
    out.flags.writeable = False
    return out
