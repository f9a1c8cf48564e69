"""The single-input continuous-time algebraic Riccati equation (CARE), batched over rows.

``A^T P + P A - P b b^T P / R + Q = 0`` by the Hamiltonian eigenvector method (MacFarlane-Potter:
the stable invariant subspace ``[X1; X2]`` of ``H = [[A, -b b^T/R], [-Q, -A^T]]`` gives
``P = X2 X1^-1``), one LAPACK eigen-decomposition per row, with scipy's
``solve_continuous_are`` as the independent second solver; both accept a solution only with
exactly N stable Hamiltonian eigenvalues and a relative residual below
:data:`RESIDUAL_TOLERANCE`. Plain functions of arrays (what the SDRE controllers solve at every
decision, :mod:`baselines.sdre`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

__all__ = ["RESIDUAL_TOLERANCE", "care_residual", "solve_care", "solve_care_scipy", "solve_care_single"]

#: Largest accepted relative CARE residual (see :func:`care_residual`).
RESIDUAL_TOLERANCE = 1e-9


def care_residual(A: np.ndarray, b: np.ndarray, Q: np.ndarray, R: float, P: np.ndarray) -> np.ndarray:
    """Relative residual of ``A^T P + P A - P b b^T P / R + Q = 0`` per row (Frobenius norms).

    ``||res|| / (2 ||A^T P|| + ||P b||^2 / R + ||Q||)``; shapes as in :func:`solve_care`.
    """
    AtP = np.swapaxes(A, -1, -2) @ P
    Pb = np.einsum("...ij,...j->...i", P, b)
    res = AtP + np.swapaxes(AtP, -1, -2) - Pb[..., :, None] * Pb[..., None, :] / R + Q
    scale = 2.0 * np.linalg.norm(AtP, axis=(-2, -1)) + np.sum(Pb * Pb, axis=-1) / R + np.linalg.norm(Q, axis=(-2, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.linalg.norm(res, axis=(-2, -1)) / scale


def solve_care(A: np.ndarray, b: np.ndarray, Q: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
    """Stabilizing solutions ``P`` of the single-input CARE for a batch of pairs.

    ``A (n, N, N)``, ``b (n, N)`` or ``(N,)``, ``Q (n, N, N)``, ``R > 0``. Returns ``P (n, N, N)``
    and ``ok (n,)``: rows where the Hamiltonian has exactly N stable eigenvalues, the solve
    succeeded and the relative residual is below :data:`RESIDUAL_TOLERANCE`. Rows with
    ``ok = False`` hold unusable values (never used by the policies).
    """
    A = np.asarray(A, dtype=float)
    n, N = A.shape[0], A.shape[-1]
    b = np.broadcast_to(np.asarray(b, dtype=float), (n, N))
    Q = np.broadcast_to(np.asarray(Q, dtype=float), (n, N, N))
    if n == 1:
        P, ok = solve_care_single(A[0], b[0], Q[0], float(R))
        return (P if ok else np.full((N, N), np.nan))[None], np.array([ok])
    H = np.empty((n, 2 * N, 2 * N))
    H[:, :N, :N] = A
    H[:, :N, N:] = -(b[:, :, None] * b[:, None, :]) / R
    H[:, N:, :N] = -Q
    H[:, N:, N:] = -np.swapaxes(A, -1, -2)
    ok = np.isfinite(H).all(axis=(1, 2))
    P = np.full((n, N, N), np.nan)
    if not ok.any():
        return P, ok
    ev, V = np.linalg.eig(np.where(ok[:, None, None], H, 0.0))
    order = np.argsort(ev.real, axis=-1)
    wr_sorted = np.take_along_axis(ev.real, order, axis=-1)
    V = np.take_along_axis(V, order[:, None, :N], axis=-1)
    ok &= (wr_sorted[:, N - 1] < 0.0) & (wr_sorted[:, N] > 0.0)
    X1t = np.swapaxes(V[:, :N, :], -1, -2)
    X2t = np.swapaxes(V[:, N:, :], -1, -2)
    with np.errstate(all="ignore"):
        try:
            P = np.real(np.linalg.solve(X1t, X2t))  # P^T = X1^-T X2^T
        except np.linalg.LinAlgError:  # some X1 singular: row by row to isolate them
            for j in range(n):
                try:
                    P[j] = np.real(np.linalg.solve(X1t[j], X2t[j]))
                except np.linalg.LinAlgError:
                    ok[j] = False
        P = 0.5 * (P + np.swapaxes(P, -1, -2))
        ok &= np.isfinite(P).all(axis=(1, 2))
        ok &= care_residual(A, b, Q, R, P) < RESIDUAL_TOLERANCE
    return P, ok


def solve_care_single(A: np.ndarray, b: np.ndarray, Q: np.ndarray, R: float) -> tuple[np.ndarray | None, bool]:
    """Single-pair path of :func:`solve_care` with direct LAPACK calls (real arithmetic).

    Returns ``(P, True)`` or ``(None, False)``; written with few numpy calls (per-decision path).
    """
    N = A.shape[0]
    H = np.empty((2 * N, 2 * N))
    H[:N, :N] = A
    H[:N, N:] = np.multiply.outer(b, b * (-1.0 / R))
    np.negative(Q, out=H[N:, :N])
    np.negative(A.T, out=H[N:, N:])
    if not np.isfinite(H).all():
        return None, False
    wr, _, _, vr, info = _dgeev(H, compute_vl=0)
    order = wr.argsort()
    if info != 0 or not (wr[order[N - 1]] < 0.0 < wr[order[N]]):
        return None, False
    # dgeev stores a conjugate pair as (Re v, Im v) in adjacent columns with the same real
    # part: both are selected together and span the same real invariant subspace.
    V = vr[:, order[:N]]
    _, _, Pt, info = _dgesv(V[:N].T, V[N:].T)  # P^T = X1^-T X2^T
    if info != 0:
        return None, False
    P = 0.5 * (Pt + Pt.T)
    AtP = A.T @ P
    Pb = P @ b
    res = (AtP + AtP.T + Q - np.multiply.outer(Pb, Pb / R)).ravel()
    AtP = AtP.ravel()
    scale = 2.0 * math.sqrt(AtP @ AtP) + (Pb @ Pb) / R + math.sqrt(Q.ravel() @ Q.ravel())
    if not (math.sqrt(res @ res) < RESIDUAL_TOLERANCE * scale):  # also false for NaN
        return None, False
    return P, True


_dgeev = scipy.linalg.lapack.dgeev
_dgesv = scipy.linalg.lapack.dgesv


def solve_care_scipy(A: np.ndarray, b: np.ndarray, Q: np.ndarray, R: float) -> np.ndarray | None:
    """``scipy.linalg.solve_continuous_are`` for one pair ``A (N, N), b (N,), Q (N, N)``, with the
    acceptance test of :func:`solve_care`; None on failure (the policies' first fallback)."""
    try:
        with np.errstate(all="ignore"):
            P = scipy.linalg.solve_continuous_are(A, b[:, None], Q, np.array([[R]]))
    except (np.linalg.LinAlgError, ValueError):
        return None
    P = 0.5 * (P + P.T)
    if not np.isfinite(P).all() or not care_residual(A, b, Q, R, P) < RESIDUAL_TOLERANCE:
        return None
    return P
