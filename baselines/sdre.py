"""``sdre`` and ``sdre-constrained``: the SDRE depth controllers of thesis chapter 3.

Both read the observation ``(w, q, z, theta, z_ref, U)`` of ``DivePlane-v0`` and the env's
*nominal* model (its SDC factorization (3.3)-(3.7) at the observed speed U), and solve a
continuous-time algebraic Riccati equation (CARE) at every decision.

``sdre`` (unconstrained fin, (3.12)-(3.18)): augmented state ``x_a1 = (w, q, z, theta, x_s1)``
with the error integral ``x_s1' = z - z_r`` (3.12), pair ``A_a1(x) = [[A(x), 0], [C, 0]]``,
``B_a1 = (B, 0)`` (3.13), weights ``Q1 = 100 I_5``, ``R1 = 1`` (Case A1) and

    delta_s = -R1^-1 B_a1^T P1(x_a1) x_a1,   P1 from the CARE (3.16).

As in the thesis, x_a1 holds the depth z itself (not the error); the integral makes z -> z_r.

``sdre-constrained`` (fin limited to +-delta_sm, (3.27)-(3.35)): slack state x_s2 with
``x_s2' = u_n`` (3.28), ``delta_s = satsin(delta_sm, x_s2)`` (3.29)-(3.30), augmented state
``x_a2 = (x_a1, x_s2)``, pair (3.31) with last column ``B_a1 satsin(delta_sm, x_s2)/x_s2``,
``B_a2 = e_6``, weight ``Q2 = diag(Q1, R1 q_s2(x_s2))`` with ``q_s2 = (satsin/x_s2)^2`` (3.33),
``R2 = 5`` (Cases A2-A5) and ``u_n = -R2^-1 B_a2^T P2(x_a2) x_a2`` (3.35).

Discrete implementation (decision interval T = ``env.T``, the fin angle held over it):

* the error integral uses the trapezoidal rule on the sampled errors:
  ``x_s1[k] = x_s1[k-1] + T/2 (e[k-1] + e[k])`` with ``x_s1[0] = 0`` (both errors are known at
  decision k, so the rule is causal);
* the slack is integrated exactly for the held ``u_n[k]``: ``x_s2[k+1] = x_s2[k] + T u_n[k]``,
  and the fin angle applied over the interval is the interval mean of the continuous-time
  ``satsin(delta_sm, x_s2(t))`` along that linear ramp (closed form, so ``|delta_s| <= delta_sm``).
  The thesis's Fig. 3.3(f) "control input (rad/s)" is ``u_n``: ``state["slack_rate"]``.

The CARE is solved (:mod:`baselines.riccati`) by the Hamiltonian eigenvector method
(MacFarlane-Potter): the stable invariant subspace ``[X1; X2]`` of ``H = [[A, -b b^T/R], [-Q,
-A^T]]`` gives ``P = X2 X1^-1``; one LAPACK eigen-decomposition of a 12x12 matrix (batched over
rows), with a real basis of the subspace in the single-row path. A solution is accepted only if
the Hamiltonian has exactly N stable eigenvalues and the relative CARE residual is below 1e-9.
Fallbacks, counted in ``diagnostics``: (1) ``scipy.linalg.solve_continuous_are``, same
acceptance test; (2) the row's last good gain (initially the gain at the origin, whose pair is
controllable, (3.17)). The controller never returns NaN. ``diagnostics`` keys: ``decisions``
(row-decisions so far), ``fast_solver_failures``, ``scipy_fallbacks`` (successful),
``last_good_gain_used`` and ``last_failure`` (message of the latest unresolved failure).
The two solvers are the policy's :attr:`~_SDREBase.care_solver` and
:attr:`~_SDREBase.care_fallback` (public attributes, replaceable, e.g. to exercise the fallbacks).

Design keywords: :class:`SDREDesign` (``q1``, ``r1``) and :class:`ConstrainedSDREDesign`
(also ``r2``, ``fin_limit``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from auv_envs.models.remus import SDCForm, dynamics_coefficients, sdc_form
from auv_envs.settings import SettingError, check_real
from baselines.base import ControllerState, DesignParameters, Policy
from baselines.riccati import solve_care, solve_care_scipy, solve_care_single

__all__ = [
    "SDRE",
    "ConstrainedSDRE",
    "ConstrainedSDREDesign",
    "SDREDesign",
    "satsin",
    "satsin_ratio",
    "satsin_interval_mean",
]

_OBSERVATION_FIELDS = ("w", "q", "z", "theta", "z_ref", "U")
_HALF_PI = 0.5 * math.pi


# ----------------------------------------------------------------------------- satsin (3.30)
def satsin(limit: float, x: Any) -> np.ndarray:
    """``satsin(delta_sm, x)`` of (3.30): ``delta_sm sin x`` for ``|x| <= pi/2``, else ``delta_sm sgn x``."""
    x = np.asarray(x, dtype=float)
    return limit * np.sin(np.clip(x, -0.5 * np.pi, 0.5 * np.pi))


def satsin_ratio(limit: float, x: Any) -> np.ndarray:
    """``satsin(delta_sm, x) / x`` with its limit ``delta_sm`` at 0 (entry of (3.31), root of (3.33))."""
    x = np.asarray(x, dtype=float)
    zero = x == 0.0
    return np.where(zero, limit, satsin(limit, x) / np.where(zero, 1.0, x))


def _satsin_antiderivative(limit: float, x: np.ndarray) -> np.ndarray:
    # F' = satsin: -cos x inside [-pi/2, pi/2] (F(+-pi/2) = 0), |x| - pi/2 outside.
    return limit * (np.maximum(np.abs(x) - 0.5 * np.pi, 0.0) - np.cos(np.clip(x, -0.5 * np.pi, 0.5 * np.pi)))


def satsin_interval_mean(limit: float, start: Any, end: Any) -> np.ndarray:
    """Mean of ``satsin(limit, x)`` for x moving linearly from ``start`` to ``end``.

    The fin angle to hold over a decision interval when the slack ramps with constant
    ``u_n``; equals ``satsin(limit, start)`` when ``start == end``.
    """
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    span = b - a
    small = np.abs(span) < 1e-6
    F = _satsin_antiderivative(limit, np.stack([a, b]))
    mean = (F[1] - F[0]) / np.where(small, 1.0, span)
    # Short ramps: midpoint rule (error below limit * span^2 / 24 < 1e-13), avoids cancellation.
    return np.where(small, satsin(limit, 0.5 * (a + b)), mean)


# ----------------------------------------------------------------------------- policies
def _weight_matrix(q: Any, n: int, label: str) -> np.ndarray:
    """Q from a scalar (``q I``), a length-n diagonal or an n x n matrix (symmetrized); SettingError otherwise."""
    expected = f"a scalar, a length-{n} diagonal or an {n}x{n} matrix, symmetric positive definite and finite"
    if isinstance(q, bool | str | bytes):
        raise SettingError(f"{label} must be {expected}, got {q!r}")
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise SettingError(f"{label} must be {expected}, got {q!r}") from None
    if arr.ndim == 0:
        M = float(arr) * np.eye(n)
    elif arr.shape == (n,):
        M = np.diag(arr)
    elif arr.shape == (n, n):
        M = 0.5 * (arr + arr.T)
    else:
        raise SettingError(f"{label} must be {expected}, got shape {arr.shape}")
    if not np.isfinite(M).all() or not np.all(np.linalg.eigvalsh(M) > 0):
        raise SettingError(f"{label} must be {expected} (symmetric positive definite), got {q!r}")
    return M


def _as_tuple(arr: np.ndarray) -> Any:
    return float(arr) if arr.ndim == 0 else tuple(_as_tuple(row) for row in arr)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SDREDesign(DesignParameters):
    """Design of ``sdre`` (Case A1 of section 3.4).

    Attributes:
        q1: the state weight Q1 of (3.16) on ``x_a1 = (w, q, z, theta, x_s1)``: a scalar (``q1 I_5``),
            a length-5 diagonal or a 5x5 symmetric positive definite matrix.
        r1: the fin weight R1 > 0.
    """

    q1: Any = 100.0
    r1: float = 1.0

    def __post_init__(self) -> None:
        _weight_matrix(self.q1, 5, "q1")
        if not isinstance(self.q1, int | float):  # arrays as (nested) tuples: the design stays comparable
            object.__setattr__(self, "q1", _as_tuple(np.asarray(self.q1, dtype=float)))
        object.__setattr__(self, "r1", check_real("r1", self.r1, 0.0, low_open=True))


@dataclasses.dataclass(frozen=True, kw_only=True)
class ConstrainedSDREDesign(SDREDesign):
    """Design of ``sdre-constrained`` (Cases A2-A5): :class:`SDREDesign` and

    Attributes:
        r2: the slack-input weight R2 > 0 of (3.34).
        fin_limit: ``delta_sm`` [rad] in (0, pi/2]; None: the env's ``control_limit`` (20 deg in Cases A2-A5).
    """

    r2: float = 5.0
    fin_limit: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "r2", check_real("r2", self.r2, 0.0, low_open=True))
        if self.fin_limit is not None:
            limit = check_real("fin_limit", self.fin_limit, 0.0, math.pi / 2, low_open=True, unit="rad")
            object.__setattr__(self, "fin_limit", limit)


class _SDREBase(Policy):
    """Shared parts: observation layout, nominal SDC at the observed speed, integral, CARE."""

    n_augmented = 5
    design_class = SDREDesign
    act_writes_state_in_place = False  # act() assigns new arrays to the state keys
    check_observation_bounds = True

    def __init__(self, env: gym.Env, design: SDREDesign | None = None) -> None:
        super().__init__(env, design)
        fields = tuple(getattr(self.env, "observation_fields", ()))
        if fields != _OBSERVATION_FIELDS or not hasattr(self.env, "nominal_model"):
            raise TypeError(f"{self.name} needs a DivePlane-v0 environment, got observation fields {fields}")
        self.model = self.env.nominal_model
        self.T = float(self.env.T)
        self.control_limit = float(self.env.control_limit)
        self.Q1 = _weight_matrix(self.design.q1, 5, "q1")
        self.R1 = self.design.r1
        #: Batched CARE solver ``(A (n, N, N), b (n, N), Q (n, N, N), R) -> (P, ok)`` tried first;
        #: with the default :func:`solve_care` a single row takes its one-pair LAPACK path.
        self.care_solver: Callable[..., tuple[np.ndarray, np.ndarray]] = solve_care
        #: One-pair solver ``(A, b, Q, R) -> P or None`` tried for the rows the first one fails.
        self.care_fallback: Callable[..., np.ndarray | None] = solve_care_scipy
        self.diagnostics = {
            "decisions": 0,
            "fast_solver_failures": 0,
            "scipy_fallbacks": 0,
            "last_good_gain_used": 0,
            "last_failure": None,
        }
        self._cached_U: np.ndarray | None = None
        self._cached_coefficients: np.ndarray | None = None

    # -------------------------------------------------------------- pieces
    def _coefficients(self, U: np.ndarray) -> np.ndarray:
        """Nominal coefficients (n, 19) at the observed speeds (float32 rounding snapped)."""
        cached = self._cached_U
        if cached is not None and cached.shape == U.shape and (cached == U).all():
            return self._cached_coefficients
        snapped = np.where(np.abs(U - self.model.U) <= 1e-6 * self.model.U, self.model.U, U)
        if np.all(snapped == self.model.U):
            coefficients = np.broadcast_to(self.model.coefficients, (len(U), self.model.coefficients.size))
        elif not np.all(U > 0.0):  # the SDC model (3.3)-(3.7) holds for forward motion only
            row = int(np.argmax(~(U > 0.0)))
            raise ValueError(
                f"{self.name}: observation U (forward speed) must be > 0 m/s, got {float(U[row])!r} (row {row})"
            )
        else:
            coefficients = dynamics_coefficients(self.model.params, snapped)
        self._cached_U, self._cached_coefficients = U.copy(), coefficients
        return coefficients

    def _sdc(self, observation: np.ndarray) -> SDCForm:
        """Nominal SDC form (3.7) at the rows' states and speeds, with a leading batch axis."""
        coefficients = self._coefficients(observation[:, 5])
        if observation.shape[0] == 1:  # scalar fast path of the model
            s = sdc_form(observation[0, :4], coefficients[0])
            return SDCForm(s.A[None], s.B[None], s.d[None])
        return sdc_form(observation[:, :4], coefficients)

    def initial_state(self, n: int) -> ControllerState:
        """Error integral x_s1 (3.12), its previous error sample, and the last good gain per row."""
        return {
            "x_s1": np.zeros(n),
            "previous_error": np.zeros(n),
            "started": np.zeros(n, dtype=bool),
            "gain": np.tile(self.K0, (n, 1)),
        }

    def _error_integral(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        """Trapezoidal update of x_s1 (3.12) from the previous and the current sampled error."""
        e = observation[:, 2] - observation[:, 4]
        increment = (0.5 * self.T) * (state["previous_error"] + e)
        state["x_s1"] = state["x_s1"] + np.where(state["started"], increment, 0.0)
        state["previous_error"] = e
        state["started"] = np.ones_like(state["started"])
        return state["x_s1"]

    def gains(self, A: np.ndarray, b: np.ndarray, Q: np.ndarray, R: float, state: ControllerState) -> np.ndarray:
        """Gains ``b^T P / R`` per row for the pairs of :meth:`pair`, with the documented fallbacks
        (counted in ``diagnostics``); sets ``state["gain"]`` (the rows' last good gains)."""
        n = A.shape[0]
        self.diagnostics["decisions"] += n
        if n == 1 and self.care_solver is solve_care:  # the common single-env case: skip the batch bookkeeping
            P1, ok1 = solve_care_single(A[0], b[0], Q[0], R)
            if ok1:
                gain = b[0] @ P1
                gain /= R
                gain = gain[None]
                state["gain"] = gain
                return gain
            ok = np.array([False])
            gains = np.zeros((1, A.shape[-1]))
        else:
            P, ok = self.care_solver(A, b, Q, R)
            ok = np.array(ok, dtype=bool)  # a copy: updated below
            gains = np.einsum("ni,nij->nj", b, np.where(ok[:, None, None], P, 0.0)) / R
        for i in np.flatnonzero(~ok):
            self.diagnostics["fast_solver_failures"] += 1
            Pi = self.care_fallback(A[i], b[i], Q[i], R)
            if Pi is not None:
                self.diagnostics["scipy_fallbacks"] += 1
                gains[i] = b[i] @ Pi / R
            else:
                self.diagnostics["last_good_gain_used"] += 1
                self.diagnostics["last_failure"] = (
                    f"decision {self.diagnostics['decisions']}, row {i}: no accepted CARE solution "
                    "(Hamiltonian solver and scipy); the row's last good gain was kept"
                )
                gains[i] = state["gain"][i]
        state["gain"] = gains  # every row: a new gain or its last good one
        return gains

    def _origin_gain(self) -> np.ndarray:
        origin = np.zeros((1, len(_OBSERVATION_FIELDS)))
        origin[0, 5] = self.model.U
        A, b, Q, R = self.pair(origin, None)
        P = solve_care_scipy(A[0], b[0], Q[0], R)
        if P is None:
            raise ValueError(f"{self.name}: no stabilizing CARE solution at the origin; check q1, r1 (and r2)")
        return b[0] @ P / R

    def pair(
        self, observation: np.ndarray, x_s2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The nominal pointwise pair ``(A_a, B_a)`` and weights ``(Q, R)`` at the rows' states
        (3.13)/(3.31)-(3.33), for observation rows ``(n, 6)``: ``A (n, N, N)``, ``b (n, N)``,
        ``Q (n, N, N)``, ``R``. ``x_s2`` is the slack (constrained law only; None = 0)."""
        raise NotImplementedError


class SDRE(_SDREBase):
    """Unconstrained SDRE depth controller (3.12)-(3.18); design keywords: :class:`SDREDesign`."""

    name = "sdre"
    n_augmented = 5
    design_class = SDREDesign

    def __init__(self, env: gym.Env, design: SDREDesign | None = None) -> None:
        super().__init__(env, design)
        self._A_template = np.zeros((5, 5))
        self._A_template[4, 2] = 1.0  # x_s1' = C x - z_r (3.12)-(3.13)
        self._Q1_batch = self.Q1[None]
        self.K0 = self._origin_gain()

    def pair(
        self, observation: np.ndarray, x_s2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        n = observation.shape[0]
        if n == 1:  # single row: preassembled template (per-decision path)
            s = sdc_form(observation[0, :4], self._coefficients(observation[:, 5])[0])
            A = self._A_template.copy()
            A[:4, :4] = s.A
            b = np.zeros(5)
            b[:4] = s.B
            return A[None], b[None], self._Q1_batch, self.R1
        sdc = self._sdc(observation)
        A = np.zeros((n, 5, 5))
        A[:, :4, :4] = sdc.A
        A[:, 4, 2] = 1.0  # x_s1' = C x - z_r (3.12)-(3.13)
        b = np.zeros((n, 5))
        b[:, :4] = sdc.B
        return A, b, np.broadcast_to(self.Q1, (n, 5, 5)), self.R1

    def act(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        x_s1 = self._error_integral(observation, state)
        A, b, Q, R = self.pair(observation, None)
        K = self.gains(A, b, Q, R, state)
        delta = -(np.sum(K[:, :4] * observation[:, :4], axis=1) + K[:, 4] * x_s1)  # (3.18)
        return (delta / self.control_limit)[:, None]


class ConstrainedSDRE(_SDREBase):
    """Fin-constrained SDRE (3.27)-(3.35) with the satsin slack variable.

    Design keywords: :class:`ConstrainedSDREDesign` (``fin_limit`` = delta_sm [rad]; default:
    the env's ``control_limit``, 20 deg in Cases A2-A5).
    """

    name = "sdre-constrained"
    n_augmented = 6
    design_class = ConstrainedSDREDesign

    def __init__(self, env: gym.Env, design: ConstrainedSDREDesign | None = None) -> None:
        super().__init__(env, design)
        self.R2 = self.design.r2
        limit = self.control_limit if self.design.fin_limit is None else self.design.fin_limit
        # fin_limit (delta_sm) in (0, pi/2]: also the env's control limit when it stands in.
        self.fin_limit = check_real("fin_limit", limit, 0.0, math.pi / 2, low_open=True, unit="rad")
        self._b = np.zeros(6)
        self._b[5] = 1.0  # B_a2 = e_6 (3.31)
        self._A_template = np.zeros((6, 6))
        self._A_template[4, 2] = 1.0
        self._Q_template = np.zeros((6, 6))
        self._Q_template[:5, :5] = self.Q1
        self.K0 = self._origin_gain()

    def initial_state(self, n: int) -> ControllerState:
        state = super().initial_state(n)
        state.update(x_s2=np.zeros(n), slack_rate=np.zeros(n))  # the slack variable (3.28)
        return state

    def pair(
        self, observation: np.ndarray, x_s2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        n = observation.shape[0]
        x_s2 = np.zeros(n) if x_s2 is None else x_s2
        if n == 1:  # single row: scalar ratio and preassembled templates (per-decision path)
            s = sdc_form(observation[0, :4], self._coefficients(observation[:, 5])[0])
            xs = float(x_s2[0])
            r = self.fin_limit if xs == 0.0 else self.fin_limit * math.sin(max(-_HALF_PI, min(_HALF_PI, xs))) / xs
            A = self._A_template.copy()
            A[:4, :4] = s.A
            A[:4, 5] = s.B * r
            Q = self._Q_template.copy()
            Q[5, 5] = self.R1 * r * r
            return A[None], self._b[None], Q[None], self.R2
        sdc = self._sdc(observation)
        ratio = satsin_ratio(self.fin_limit, x_s2)
        A = np.zeros((n, 6, 6))
        A[:, :4, :4] = sdc.A
        A[:, 4, 2] = 1.0
        A[:, :4, 5] = sdc.B * ratio[:, None]  # B_a1 satsin(delta_sm, x_s2) / x_s2 (3.31)
        Q = np.zeros((n, 6, 6))
        Q[:, :5, :5] = self.Q1
        Q[:, 5, 5] = self.R1 * ratio * ratio  # R1 q_s2(x_s2) (3.33)
        return A, np.broadcast_to(self._b, (n, 6)), Q, self.R2

    def act(self, observation: np.ndarray, state: ControllerState) -> np.ndarray:
        x_s1 = self._error_integral(observation, state)
        x_s2 = state["x_s2"]
        A, b, Q, R = self.pair(observation, x_s2)
        K = self.gains(A, b, Q, R, state)
        u_n = -(np.sum(K[:, :4] * observation[:, :4], axis=1) + K[:, 4] * x_s1 + K[:, 5] * x_s2)  # (3.35)
        x_s2_next = x_s2 + self.T * u_n  # (3.28), exact for u_n held over the interval
        delta = satsin_interval_mean(self.fin_limit, x_s2, x_s2_next)
        state["x_s2"] = x_s2_next
        state["slack_rate"] = u_n
        return (delta / self.control_limit)[:, None]
