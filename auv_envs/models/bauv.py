"""Yaw-plane model of the biorobotic AUV (BAUV) driven by two oscillating pectoral fins.

Pure numpy/scipy model code (no gymnasium). Thesis references: chapter 2, equations
(2.1)-(2.11); sampled-data model (4.2)-(4.7); parameters of section 4.3.

Conventions (SI units, radians):

* state ``x = (v, r, psi)``: lateral (sway) velocity [m/s], yaw rate [rad/s], heading [rad];
* control ``beta``: fin bias (mean) angle [rad], held constant over one decision interval
  ``T = m_o / f`` (``m_o`` fin cycles of frequency ``f``);
* fin force ``f_y(t) = phi(t)^T (f_a + beta f_b)`` [N] and moment
  ``m_y(t) = phi(t)^T (m_a + beta m_b)`` [N m] per fin (2.5), with the harmonic basis
  ``phi(t) = [1, sin wt, cos wt, ..., sin Nwt, cos Nwt]`` (2.4), ``w = 2 pi f``;
* net force and moment ``F_y = n_fins f_y``, ``M_y = n_fins (d_f f_y + m_y)`` (text after (2.9)).

The thesis states ``n_fins = 2`` but its reported gains are reproduced (within about 5 %)
only with ``n_fins = 1``; the default is therefore 1 (see docs/reproduction.md, "BAUV model").

One module for one model (parameters, exosystem, exact sampled-data model, intersample
response, perturbed copies): about 560 lines, most of them the thesis's equations in docstrings.
The batched maps of many perturbed plants live in :mod:`auv_envs.models.bauv_batched`, the wave
disturbance (one harmonic, Remark 2, or a sum of them, e.g. from a spectrum) in
:mod:`auv_envs.models.waves` (re-exported here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property, lru_cache

import numpy as np
import scipy.linalg
import scipy.signal

from auv_envs.models.uncertainty import check_uncertainty, factors_from_uniforms
from auv_envs.models.waves import Wave, WaveDisturbance, wave_harmonics, wave_state

__all__ = [
    "HYDRODYNAMIC_COEFFICIENTS",
    "FIN_VECTORS",
    "PLANT_FACTOR_NAMES",
    "BAUVParameters",
    "Wave",
    "WaveDisturbance",
    "SampledDataModel",
    "IntersampleResponse",
    "BAUVYawModel",
    "continuous_matrices",
    "fin_input_matrices",
    "harmonic_basis",
    "harmonic_generator",
    "fin_force_moment",
    "net_fin_load",
    "sampled_data_model",
    "affine_map",
    "harmonics_at_zero",
    "intersample_response",
    "perturb_parameters",
    "draw_plant_factors",
    "plant_factors_from_uniforms",
]

HYDRODYNAMIC_COEFFICIENTS = ("Y_rdot", "Y_vdot", "Y_r", "Y_v", "N_rdot", "N_vdot", "N_r", "N_v")
FIN_VECTORS = ("f_a", "f_b", "m_a", "m_b")
#: Names of the factors accepted by :func:`perturb_parameters`.
PLANT_FACTOR_NAMES = HYDRODYNAMIC_COEFFICIENTS + FIN_VECTORS

# Section 4.3 (CFD Fourier coefficients of one fin at f = 8 Hz, from ref. [28] of the thesis).
_F_A = (0.0, -40.0893, -43.6632, -0.3885, 0.6215, 6.2154, -10.17, -0.1554, 0.6992)
_F_B = (68.9975, 0.4451, -16.4704, 64.1009, -19.5864, -0.8903, -2.2257, 2.2257, 4.8966)
_M_A = (0.0054, 0.6037, 0.4895, 0.0, -0.0054, 0.0, -0.0925, 0.0, -0.0054)
_M_B = (-0.5297, -0.3739, -0.0935, -0.2493, 0.1246, 0.0312, -0.0312, 0.0935, 0.0)


@dataclass(frozen=True)
class BAUVParameters:
    """Physical and hydrodynamic parameters of the BAUV yaw plane (thesis section 4.3).

    ============  =========================================  ==========  ==========
    field         meaning                                    unit        default
    ============  =========================================  ==========  ==========
    U             forward speed (held constant)              m/s         0.7
    m             mass                                       kg          18.826
    Iz            yaw moment of inertia                      kg m^2      1.77
    X_G           longitudinal position of the CG            m           -0.012
    Y_rdot ...    hydrodynamic coefficients of (2.6)/(2.8)   SI          section 4.3
    f_a, f_b      fin force Fourier vectors (2.5)            N, N/rad    section 4.3
    m_a, m_b      fin moment Fourier vectors (2.5)           N m, N m/rad section 4.3
    fin_offset    moment arm d_f of the fin force            m           0.01
    fin_frequency fin oscillation frequency f                Hz          8.0
    n_fins        multiplier of one fin's force and moment   --          1
    ============  =========================================  ==========  ==========

    The Fourier vectors have ``2N + 1`` entries (N harmonics, N = 4 in the thesis). Instances
    are immutable; use :meth:`replace` (or :func:`perturb_parameters`) to derive variants.
    """

    U: float = 0.7
    m: float = 18.826
    Iz: float = 1.77
    X_G: float = -0.012
    Y_rdot: float = -0.3781
    Y_vdot: float = -5.6198
    Y_r: float = 1.1694
    Y_v: float = -12.0868
    N_rdot: float = -0.3781
    N_vdot: float = -0.8967
    N_r: float = -1.0186
    N_v: float = -4.9587
    f_a: tuple[float, ...] = _F_A
    f_b: tuple[float, ...] = _F_B
    m_a: tuple[float, ...] = _M_A
    m_b: tuple[float, ...] = _M_B
    fin_offset: float = 0.01
    fin_frequency: float = 8.0
    n_fins: int = 1

    def __post_init__(self) -> None:
        # Runs for every perturbed copy (each reset with plant uncertainty): plain Python checks.
        for name in FIN_VECTORS:
            value = getattr(self, name)
            if not (type(value) is tuple and all(type(v) is float for v in value)):
                value = tuple(float(v) for v in np.ravel(value))
            object.__setattr__(self, name, value)
        lengths = {len(getattr(self, name)) for name in FIN_VECTORS}
        if len(lengths) != 1 or (n := lengths.pop()) % 2 != 1 or n < 1:
            raise ValueError(
                "f_a, f_b, m_a, m_b must all have the same odd length 2N+1 "
                f"(got lengths {[len(getattr(self, k)) for k in FIN_VECTORS]})"
            )
        for name in FIN_VECTORS:
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f"{name} must be finite")
        for name in _scalar_field_names():
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.U <= 0:
            raise ValueError(f"U (forward speed) must be > 0 m/s, got {self.U}")
        if self.m <= 0 or self.Iz <= 0:
            raise ValueError(f"m and Iz must be > 0, got m={self.m}, Iz={self.Iz}")
        if self.fin_frequency <= 0:
            raise ValueError(f"fin_frequency must be > 0 Hz, got {self.fin_frequency}")
        if int(self.n_fins) != self.n_fins or self.n_fins < 1:
            raise ValueError(f"n_fins must be a positive integer, got {self.n_fins!r}")
        object.__setattr__(self, "n_fins", int(self.n_fins))

    @property
    def n_harmonics(self) -> int:
        """Number N of harmonics in the fin force series."""
        return (len(self.f_a) - 1) // 2

    def replace(self, **changes: object) -> BAUVParameters:
        """Return a copy with the given fields changed (validated again)."""
        valid = _field_names()
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise TypeError(f"unknown BAUVParameters field(s) {unknown}; valid: {sorted(valid)}")
        return replace(self, **changes)


@lru_cache(maxsize=1)
def _field_names() -> frozenset[str]:
    return frozenset(f.name for f in fields(BAUVParameters))


@lru_cache(maxsize=1)
def _scalar_field_names() -> tuple[str, ...]:
    return tuple(f.name for f in fields(BAUVParameters) if f.name not in FIN_VECTORS)


def continuous_matrices(params: BAUVParameters) -> tuple[np.ndarray, np.ndarray]:
    """Matrices ``A`` (3x3) and ``B_v`` (3x2) of the linearized yaw dynamics (2.8)-(2.9).

    ``xdot = A x + B_v (F_y, M_y)`` with ``x = (v, r, psi)``.
    """
    p = params
    mass = np.array([[p.m - p.Y_vdot, p.m * p.X_G - p.Y_rdot], [p.m * p.X_G - p.N_vdot, p.Iz - p.N_rdot]])
    damping = np.array([[p.Y_v * p.U, p.Y_r * p.U - p.m * p.U], [p.N_v * p.U, p.N_r * p.U - p.m * p.X_G * p.U]])
    A = np.zeros((3, 3))
    A[:2, :2] = np.linalg.solve(mass, damping)
    A[2, 1] = 1.0  # psidot = r
    B_v = np.zeros((3, 2))
    B_v[:2, :] = np.linalg.inv(mass)
    return A, B_v


def net_fin_load(f: np.ndarray | float, m: np.ndarray | float, fin_offset: float, n_fins: int) -> tuple:
    """Net lateral force and yaw moment of ``n_fins`` fins from one fin's force ``f`` and moment ``m``.

    ``F_y = n f`` and ``M_y = n (d_f f + m)`` (text after (2.9)): the fin force acts at the moment
    arm ``d_f``. The one place of this formula; ``f``, ``m`` may be values, Fourier vectors (2.5) or
    stacks of them (any broadcastable arrays), since the map is linear.
    """
    return n_fins * f, n_fins * (fin_offset * f + m)


def fin_input_matrices(params: BAUVParameters, B_v: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Matrices ``G_c, G_v`` (3 x (2N+1)) with ``xdot = A x + (G_c + beta G_v) phi(t)`` (2.10).

    ``G_c = B_v [n f_a^T; n (d_f f_a + m_a)^T]`` and likewise ``G_v`` with ``f_b, m_b``
    (``B_v`` of :func:`continuous_matrices`, computed if not given).
    """
    if B_v is None:
        _, B_v = continuous_matrices(params)
    n, d = params.n_fins, params.fin_offset
    f_a, f_b, m_a, m_b = (np.asarray(getattr(params, k)) for k in FIN_VECTORS)
    G_c = B_v @ np.vstack(net_fin_load(f_a, m_a, d, n))
    G_v = B_v @ np.vstack(net_fin_load(f_b, m_b, d, n))
    return G_c, G_v


def harmonic_basis(t: np.ndarray | float, frequency: float, n_harmonics: int) -> np.ndarray:
    """Harmonic vector ``phi(t)`` of (2.4), shape ``t.shape + (2N+1,)``."""
    t = np.asarray(t, dtype=float)
    k = np.arange(1, n_harmonics + 1)
    wt = 2.0 * np.pi * frequency * t[..., None] * k
    out = np.empty(t.shape + (2 * n_harmonics + 1,))
    out[..., 0] = 1.0
    out[..., 1::2] = np.sin(wt)
    out[..., 2::2] = np.cos(wt)
    return out


def harmonic_generator(frequency: float, n_harmonics: int) -> np.ndarray:
    """Exosystem matrix ``S`` with ``d/dt phi(t) = S phi(t)`` for the basis of (2.4)."""
    n = 2 * n_harmonics + 1
    S = np.zeros((n, n))
    w = 2.0 * np.pi * frequency
    for k in range(1, n_harmonics + 1):
        i = 2 * k - 1  # (sin kwt, cos kwt) at (i, i+1)
        S[i, i + 1] = k * w
        S[i + 1, i] = -k * w
    return S


def fin_force_moment(
    t: np.ndarray | float, beta: np.ndarray | float, params: BAUVParameters
) -> tuple[np.ndarray, np.ndarray]:
    """Net fin force ``F_y`` [N] and moment ``M_y`` [N m] at times ``t`` for bias ``beta`` [rad]."""
    phi = harmonic_basis(t, params.fin_frequency, params.n_harmonics)
    beta = np.asarray(beta, dtype=float)
    f_a, f_b, m_a, m_b = (np.asarray(getattr(params, k)) for k in FIN_VECTORS)
    f_y = phi @ f_a + beta * (phi @ f_b)
    m_y = phi @ m_a + beta * (phi @ m_b)
    return net_fin_load(f_y, m_y, params.fin_offset, params.n_fins)


def _augmented_generator(params: BAUVParameters, wave: Wave | None) -> np.ndarray:
    """Generator of the plant augmented with the exosystems of phi, beta*phi and the wave.

    Augmented state ``(x, phi, beta phi, s)`` with ``s = (sin w_w t, cos w_w t)``: since beta
    is constant over a decision interval, ``beta phi`` obeys the same exosystem as ``phi``,
    so one matrix exponential gives the exact response (4.5) without quadrature. A sum of K
    harmonics has one such oscillator each, ``s = (sin w_1 t, cos w_1 t, ..., sin w_K t,
    cos w_K t)`` (superposition: the plant is linear in the disturbance); without a wave ``s``
    keeps two (unused) states.
    """
    A, B_v = continuous_matrices(params)
    G_c, G_v = fin_input_matrices(params, B_v)
    S = harmonic_generator(params.fin_frequency, params.n_harmonics)
    nh = S.shape[0]
    components = wave_harmonics(wave)
    n = 3 + 2 * nh + 2 * max(1, len(components))
    Z = np.zeros((n, n))
    Z[:3, :3] = A
    Z[:3, 3 : 3 + nh] = G_c
    Z[:3, 3 + nh : 3 + 2 * nh] = G_v
    Z[3 : 3 + nh, 3 : 3 + nh] = S
    Z[3 + nh : 3 + 2 * nh, 3 + nh : 3 + 2 * nh] = S
    for j, component in enumerate(components):
        c = 3 + 2 * nh + 2 * j
        ww = 2.0 * np.pi * component.frequency
        Z[:3, c : c + 2] = B_v @ component.input_matrix()
        Z[c : c + 2, c : c + 2] = [[0.0, ww], [-ww, 0.0]]
    return Z


@dataclass(frozen=True)
class SampledDataModel:
    """Exact sampled-data model (4.6): ``x[k+1] = Ad x[k] + Bd beta_k + du (+ Ew s_k)``.

    ``s_k = (sin w_w kT, cos w_w kT)`` is the wave oscillator state at the sample (``Ew`` is
    3x2, zero without waves); for a sum of K harmonics ``Ew`` is 3x2K and ``s_k`` stacks the
    K pairs (:func:`~auv_envs.models.waves.wave_state`). ``T`` is the decision interval [s].
    The transfer function (4.7) from beta to psi is ``gain * n(z)/d(z)``; ``numerator`` and
    ``denominator`` are its coefficient arrays (highest power first, numerator monic times ``gain``).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    du: np.ndarray
    Ew: np.ndarray
    T: float
    #: Affine maps ``(Ad_j, Bd_j, du_j, Ew_j)`` from ``x[k]`` to the exact state at the interior
    #: quadrature nodes ``kT + j T / N``, ``j = 1..N-1`` (``N = 5 m_o``), for the position
    #: integral (2.7): the trapezoidal rule on N equispaced nodes integrates the fin-driven
    #: harmonics 1..4 of every fin cycle exactly, leaving only the slow part's O(h^2) error.
    node_maps: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], ...] = field(repr=False, default=())

    @cached_property
    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator) of ``C (zI - Ad)^-1 Bd`` with ``C = [0, 0, 1]``."""
        num, den = scipy.signal.ss2tf(self.Ad, self.Bd[:, None], np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 1)))
        num = np.asarray(num[0], dtype=float)
        # ss2tf pads to degree 3; the leading (relative-degree) coefficient is zero analytically.
        if abs(num[0]) <= 1e-12 * max(1.0, np.max(np.abs(num))):
            num = num[1:]
        return num, np.asarray(den, dtype=float)

    @property
    def numerator(self) -> np.ndarray:
        return self.transfer_function[0]

    @property
    def denominator(self) -> np.ndarray:
        return self.transfer_function[1]

    @property
    def gain(self) -> float:
        """High-frequency gain k_p of (4.7): leading coefficient of the numerator (= C Bd)."""
        return float(self.numerator[0])

    @property
    def poles(self) -> np.ndarray:
        """Open-loop poles (eigenvalues of Ad), sorted by real part."""
        return np.sort_complex(np.linalg.eigvals(self.Ad))

    @property
    def zeros(self) -> np.ndarray:
        """Open-loop zeros (roots of n(z)), sorted by real part."""
        return np.sort_complex(np.roots(self.numerator))

    @property
    def is_minimum_phase(self) -> bool:
        return bool(np.all(np.abs(self.zeros) < 1.0))

    def step(self, x: np.ndarray, beta: float, s: np.ndarray | None = None) -> np.ndarray:
        """One exact decision interval from state ``x`` with bias ``beta`` [rad]."""
        out = self.Ad @ x + self.Bd * beta + self.du
        if s is not None:
            out = out + self.Ew @ s
        return out


#: Trapezoidal nodes per fin cycle for the position integral: N equispaced nodes integrate a
#: trigonometric polynomial of degree < N over a period exactly; the fin series has degree 4.
POSITION_NODES_PER_CYCLE = 5


def sampled_data_model(
    params: BAUVParameters, cycles_per_decision: int = 1, wave: Wave | None = None
) -> SampledDataModel:
    """Exact discretization (4.2)-(4.6) over ``T = cycles_per_decision / f``.

    The decision instants are multiples of the fin period, so ``phi(kT) = phi(0)`` and the
    fin terms are the same affine map at every step; one matrix exponential of the
    augmented generator gives ``Ad``, ``Bd``, ``du`` (and the wave map ``Ew``) exactly.
    """
    if int(cycles_per_decision) != cycles_per_decision or cycles_per_decision < 1:
        raise ValueError(f"cycles_per_decision must be a positive integer, got {cycles_per_decision!r}")
    T = int(cycles_per_decision) / params.fin_frequency
    Z = _augmented_generator(params, wave)
    Ad, Bd, du, Ew = affine_map(scipy.linalg.expm(Z * T), params.n_harmonics)
    n_nodes = POSITION_NODES_PER_CYCLE * int(cycles_per_decision)
    step = scipy.linalg.expm(Z * (T / n_nodes))
    nodes, E = [], np.eye(Z.shape[0])
    for _ in range(1, n_nodes):
        E = step @ E
        nodes.append(affine_map(E, params.n_harmonics))
    return SampledDataModel(Ad, Bd, du, Ew, T, tuple(nodes))


@lru_cache(maxsize=8)
def harmonics_at_zero(n_harmonics: int) -> np.ndarray:
    """``phi(0)`` (read-only): every decision instant is a multiple of the fin period."""
    phi0 = harmonic_basis(0.0, 1.0, n_harmonics)
    phi0.flags.writeable = False
    return phi0


def affine_map(E: np.ndarray, n_harmonics: int) -> tuple[np.ndarray, ...]:
    """Split an augmented transition matrix into (Ad, Bd, du, Ew) for phi(t0) = phi(0); ``Ew`` is
    the rows of x on the wave oscillators (every column after the fin exosystems)."""
    nh = 2 * n_harmonics + 1
    phi0 = harmonics_at_zero(n_harmonics)
    return (
        E[:3, :3].copy(),
        E[:3, 3 + nh : 3 + 2 * nh] @ phi0,
        E[:3, 3 : 3 + nh] @ phi0,
        E[:3, 3 + 2 * nh :].copy(),
    )


@dataclass(frozen=True)
class IntersampleResponse:
    """Exact response inside one decision interval: times [s], states (n, 3), F_y [N], M_y [N m]."""

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray
    moment: np.ndarray


@lru_cache(maxsize=64)
def _intersample_propagators(
    params: BAUVParameters, wave: tuple[WaveDisturbance, ...], T: float, n_points: int
) -> np.ndarray:
    """Rows 0-2 of ``expm(Z tau_j)`` for ``n_points`` equispaced ``tau_j`` in ``[0, T]``: (n_points, 3, dim)."""
    Z = _augmented_generator(params, wave or None)  # () is no wave
    out = np.array([scipy.linalg.expm(Z * tau)[:3] for tau in np.linspace(0.0, T, n_points)])
    out.setflags(write=False)
    return out


def intersample_response(
    params: BAUVParameters,
    x0: np.ndarray,
    beta: float,
    t0: float,
    T: float,
    n_points: int = 33,
    wave: Wave | None = None,
) -> IntersampleResponse:
    """Exact states, net fin force and moment at ``n_points`` equispaced times in ``[t0, t0+T]``.

    ``t0`` must be a multiple of the fin period (a decision instant). Uses one matrix
    exponential per point (cached per plant and ``n_points``, since figures call this at every
    step), so it is meant for plots and diagnostics, not the stepping path.
    """
    if n_points < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points}")
    components = wave_harmonics(wave)
    propagators = _intersample_propagators(params, components, float(T), int(n_points))
    nh = 2 * params.n_harmonics + 1
    z0 = np.zeros(propagators.shape[2])
    z0[:3] = x0
    phi0 = harmonic_basis(t0, params.fin_frequency, params.n_harmonics)
    z0[3 : 3 + nh] = phi0
    z0[3 + nh : 3 + 2 * nh] = beta * phi0
    if components:
        z0[3 + 2 * nh :] = wave_state(components, t0)
    xs = propagators @ z0
    t = t0 + np.linspace(0.0, T, n_points)
    force, moment = fin_force_moment(t, beta, params)
    for component in components:
        fw, mw = component.force_moment(t)
        force, moment = force + fw, moment + mw
    return IntersampleResponse(t, xs, force, moment)


def perturb_parameters(
    params: BAUVParameters,
    factors: dict[str, float] | None = None,
    *,
    plant_uncertainty: float | None = None,
    rng: np.random.Generator | None = None,
) -> BAUVParameters:
    """Scale hydrodynamic coefficients and fin vectors of ``params``.

    Either ``factors`` (mapping from names in :data:`PLANT_FACTOR_NAMES` to multiplicative
    factors; missing names keep factor 1) or ``plant_uncertainty=p`` with ``rng``: every factor
    is drawn independently and uniformly from ``[1 - p, 1 + p]``.
    """
    if (factors is None) == (plant_uncertainty is None):
        raise ValueError("give exactly one of factors=... or plant_uncertainty=...")
    if plant_uncertainty is not None:
        if rng is None:
            raise ValueError("plant_uncertainty=... needs rng (a numpy Generator)")
        factors = draw_plant_factors(plant_uncertainty, rng)
    assert factors is not None
    unknown = sorted(set(factors) - set(PLANT_FACTOR_NAMES))
    if unknown:
        raise ValueError(f"unknown plant factor(s) {unknown}; valid: {list(PLANT_FACTOR_NAMES)}")
    changes: dict[str, object] = {}
    for name, value in factors.items():
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"plant factor {name} must be finite, got {value}")
        base = getattr(params, name)
        changes[name] = tuple(value * v for v in base) if name in FIN_VECTORS else value * base
    return params.replace(**changes)


def draw_plant_factors(uncertainty: float, rng: np.random.Generator) -> dict[str, float]:
    """Factors uniform in ``[1 - p, 1 + p]`` for every name of :data:`PLANT_FACTOR_NAMES`.

    Takes ``len(PLANT_FACTOR_NAMES)`` draws of ``rng.random()`` (the values ``rng.uniform``
    would give, bit for bit).
    """
    check_uncertainty(uncertainty)
    return plant_factors_from_uniforms(uncertainty, rng.random(len(PLANT_FACTOR_NAMES)))


def plant_factors_from_uniforms(uncertainty: float, u: np.ndarray) -> dict[str, float]:
    """:func:`draw_plant_factors` from given uniforms ``u`` in [0, 1), one per factor name."""
    return factors_from_uniforms(PLANT_FACTOR_NAMES, uncertainty, u)


class BAUVYawModel:
    """A BAUV yaw plant: parameters, decision interval and optional wave, with cached maps.

    ``wave``: None, a :class:`WaveDisturbance` or a list/tuple of them (their sum, kept as a tuple).

    This is what ``env.unwrapped.nominal_model`` returns. Methods:
    :meth:`continuous`, :meth:`sampled_data`, :meth:`intersample`.
    """

    def __init__(
        self,
        params: BAUVParameters | None = None,
        cycles_per_decision: int = 1,
        wave: Wave | list[WaveDisturbance] | None = None,
    ) -> None:
        self.params = params if params is not None else BAUVParameters()
        if int(cycles_per_decision) != cycles_per_decision or cycles_per_decision < 1:
            raise ValueError(f"cycles_per_decision must be a positive integer, got {cycles_per_decision!r}")
        self.cycles_per_decision = int(cycles_per_decision)
        components = wave_harmonics(wave)  # checked here, not at the first use
        self.wave: Wave | None = wave if wave is None or isinstance(wave, WaveDisturbance) else components
        self._sampled: SampledDataModel | None = None

    @property
    def T(self) -> float:
        """Decision interval [s]."""
        return self.cycles_per_decision / self.params.fin_frequency

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B_v)`` of (2.9)."""
        return continuous_matrices(self.params)

    def sampled_data(self) -> SampledDataModel:
        """Exact sampled-data model (4.6), computed once and cached."""
        if self._sampled is None:
            self._sampled = sampled_data_model(self.params, self.cycles_per_decision, self.wave)
        return self._sampled

    def intersample(self, x0: np.ndarray, beta: float, t0: float, n_points: int = 33) -> IntersampleResponse:
        """Exact response inside the decision interval starting at ``t0``."""
        return intersample_response(self.params, x0, beta, t0, self.T, n_points, self.wave)

    def __repr__(self) -> str:
        return (
            f"BAUVYawModel(fin_offset={self.params.fin_offset}, n_fins={self.params.n_fins}, "
            f"f={self.params.fin_frequency} Hz, T={self.T} s, wave={self.wave is not None})"
        )
